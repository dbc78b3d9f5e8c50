"""Plots of a `bench tune` study, written as PNGs by save_plots. Only COMPLETE trials with a finite cost count.

- history.png: the cost of each completed trial in trial-number order (its "spread" over seeds as an error bar),
  the best cost so far, and the cost of the paper's parameters (dashed, "paper") when the study knows it; a log
  cost axis when the costs span more than LOG_DECADES decades.
- importances.png: how much each parameter matters for reaching the study's best costs: optuna's PED-ANOVA
  importances (deterministic: no random forest, no seed), normalised to sum to 1, most important on top.
- surface.png: the completed trials in the plane of the two most important parameters, coloured by cost, over
  the cost interpolated between them (when there are MIN_CONTOUR_POINTS distinct points or more), the best trial
  marked; log axes for the parameters searched on a log scale.

A plot that cannot be drawn (too few trials, a single parameter) is not written; save_plots says why instead.
The figures are drawn on matplotlib's Agg canvas directly (no pyplot): the caller's figures and backend are
left alone.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.tri import Triangulation
from optuna.distributions import CategoricalDistribution
from optuna.importance import PedAnovaImportanceEvaluator, get_param_importances
from optuna.study import StudyDirection
from optuna.trial import FrozenTrial, TrialState

from bench.errors import BenchError

PLOTS = ("history", "importances", "surface")
LOG_DECADES = 1.0            # a cost axis (or colour scale) is logarithmic beyond this many decades
MIN_IMPORTANCE_TRIALS = 2    # completed trials the importances need
MIN_SURFACE_TRIALS = 3       # completed trials (with both parameters) the surface needs
MIN_CONTOUR_POINTS = 8       # distinct points the interpolated background needs
TOP_TRIALS = 5               # PED-ANOVA's top quantile holds at least this many trials (up to half the study)
CONTOUR_LEVELS = 12
CMAP = "viridis"
DPI = 100
FIGSIZE = (7.0, 4.5)


class PlotError(BenchError):
    """The plots could not be written (the output directory cannot be created or written)."""


def _finite(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _first_line(exc: BaseException) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__


def completed_trials(study) -> list[FrozenTrial]:
    """The study's COMPLETE trials with a finite cost, in trial-number order (single-objective studies)."""
    trials = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    return sorted((t for t in trials if _finite(t.value)), key=lambda t: t.number)


def _study_reason(study) -> str | None:
    """Why nothing can be plotted of the study, or None."""
    if len(study.directions) > 1:
        return "multi-objective study"
    if not study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)):
        return "no completed trial"
    if not completed_trials(study):
        return "no completed trial with a finite cost"
    return None


def varying_params(trials: list[FrozenTrial]) -> list[str]:
    """The names of the parameters that take more than one value over `trials`, sorted."""
    values: dict[str, set] = {}
    for trial in trials:
        for name, value in trial.params.items():
            values.setdefault(name, set()).add(value)
    return sorted(name for name, seen in values.items() if len(seen) > 1)


def _params_reason(trials: list[FrozenTrial]) -> str | None:
    names = varying_params(trials)
    if not names:
        return "no varying parameter"
    return "one parameter" if len(names) == 1 else None


def _enough_trials(study, minimum: int) -> list[FrozenTrial] | str:
    """The completed trials when there are at least `minimum`, else why not."""
    reason = _study_reason(study)
    if reason:
        return reason
    trials = completed_trials(study)
    return trials if len(trials) >= minimum else f"fewer than {minimum} completed trials"


def _ranking(study) -> dict[str, float] | str:
    """The importances, most important first, or why there are none (without the plot's name)."""
    trials = _enough_trials(study, MIN_IMPORTANCE_TRIALS)
    if isinstance(trials, str):
        return trials
    reason = _params_reason(trials)
    if reason:
        return reason
    if len({t.value for t in trials}) == 1:
        return "every completed trial has the same cost"
    return _evaluate_importances(study, varying_params(trials), len(trials))


def param_importances(study) -> dict[str, float] | str:
    """Each varying parameter's normalised PED-ANOVA importance, most important first, or why there are none."""
    ranked = _ranking(study)
    return f"{ranked}: no importances" if isinstance(ranked, str) else ranked


def _evaluate_importances(study, names: list[str], n_trials: int) -> dict[str, float] | str:
    quantile = min(0.5, max(0.1, TOP_TRIALS / n_trials))
    evaluator = PedAnovaImportanceEvaluator(target_quantile=quantile)
    try:
        with warnings.catch_warnings():   # optuna warns of small studies: the plot is still worth drawing
            warnings.simplefilter("ignore")
            raw = get_param_importances(study, evaluator=evaluator, params=names)
    except Exception as exc:   # an optional plot: any failure of optuna's evaluator is its reason, not a crash
        return f"optuna's importances failed ({_first_line(exc)})"
    if not all(_finite(v) for v in raw.values()):
        return "importances not finite"
    return dict(sorted(raw.items(), key=lambda item: (-item[1], item[0])))


def most_important(study, k: int = 2) -> list[str]:
    """The names of the k most important parameters, most important first ([] when there are no importances)."""
    ranked = _ranking(study)
    return [] if isinstance(ranked, str) else list(ranked)[:k]


def _figure(size: tuple[float, float] = FIGSIZE) -> tuple[Figure, object]:
    fig = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(fig)
    return fig, fig.add_subplot()


def _log_worthy(values) -> bool:
    """Whether values are all positive and span more than LOG_DECADES decades."""
    values = [v for v in values if v is not None]
    return bool(values) and min(values) > 0 and math.log10(max(values) / min(values)) > LOG_DECADES


def _minimise(study) -> bool:
    return study.direction != StudyDirection.MAXIMIZE


def _spread(trial: FrozenTrial) -> float:
    spread = trial.user_attrs.get("spread")
    return float(spread) if _finite(spread) and spread >= 0 else 0.0


def paper_cost(study) -> float | None:
    """The study's "paper_cost" user attribute when it is a finite number, else None."""
    cost = study.user_attrs.get("paper_cost")
    return float(cost) if _finite(cost) else None


def _best_so_far(costs: list[float], minimise: bool) -> np.ndarray:
    accumulate = np.minimum.accumulate if minimise else np.maximum.accumulate
    return accumulate(np.asarray(costs, dtype=float))


def _points_label(study, shown: int) -> str:
    complete = len(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)))
    hidden = f"; {complete - shown} of infinite cost not shown" if complete > shown else ""
    return f"completed trial ({shown}{hidden})"


def history_figure(study) -> Figure | str:
    """The history plot of the study, or why it cannot be drawn."""
    reason = _study_reason(study)
    if reason:
        return f"{reason}: no history"
    trials = completed_trials(study)
    numbers, costs = [t.number for t in trials], [float(t.value) for t in trials]
    fig, ax = _figure()
    ax.errorbar(numbers, costs, yerr=[_spread(t) for t in trials], fmt="o", ms=4, capsize=2, elinewidth=0.8,
                color="tab:blue", label=_points_label(study, len(trials)))
    ax.plot(numbers, _best_so_far(costs, _minimise(study)), drawstyle="steps-post", color="tab:green",
            label="best so far")
    paper = paper_cost(study)
    if paper is not None:
        ax.axhline(paper, linestyle="--", color="tab:red", label="paper")
    if _log_worthy(costs + [paper]):
        ax.set_yscale("log")
    ax.set_xlabel("trial number")
    ax.set_ylabel("cost")
    ax.set_title(f"{study.study_name}: cost per trial")
    ax.grid(alpha=0.3)
    ax.legend(loc="best")
    return fig


def _distribution(name: str, trials: list[FrozenTrial]):
    """The distribution `name` was searched over (the latest trial's, should the space have changed)."""
    return next(t.distributions[name] for t in reversed(trials) if name in t.distributions)


def _is_log(name: str, trials: list[FrozenTrial]) -> bool:
    return bool(getattr(_distribution(name, trials), "log", False))


def importances_figure(study) -> Figure | str:
    """The importances bar chart of the study, or why it cannot be drawn."""
    ranked = param_importances(study)
    if isinstance(ranked, str):
        return ranked
    trials = completed_trials(study)
    names = list(ranked)[::-1]   # barh draws bottom-up: the most important on top
    values = [ranked[n] for n in names]
    labels = [f"{n} (log)" if _is_log(n, trials) else n for n in names]
    fig, ax = _figure((FIGSIZE[0], max(2.5, 1.5 + 0.45 * len(names))))
    ax.barh(labels, values, color="tab:blue")
    for row, value in enumerate(values):
        ax.text(value, row, f" {value:.2f}", va="center")
    ax.set_xlim(0.0, max(max(values) * 1.15, 1e-9))
    ax.set_xlabel("importance (PED-ANOVA, normalised)")
    ax.set_title(f"{study.study_name}: parameter importances")
    return fig


@dataclass(frozen=True)
class _Axis:
    """One parameter as a surface axis: log scale, or the choices of a categorical one (plotted at 0, 1, ...)."""

    name: str
    log: bool
    choices: tuple | None

    @classmethod
    def of(cls, name: str, trials: list[FrozenTrial]) -> _Axis:
        dist = _distribution(name, trials)
        if isinstance(dist, CategoricalDistribution):
            return cls(name, False, tuple(dist.choices))
        return cls(name, bool(getattr(dist, "log", False)), None)

    def coords(self, trials: list[FrozenTrial]) -> np.ndarray:
        """The trials' values in data coordinates."""
        if self.choices is not None:
            return np.array([self.choices.index(t.params[self.name]) for t in trials], dtype=float)
        return np.array([float(t.params[self.name]) for t in trials])

    def flat(self, coords: np.ndarray) -> np.ndarray:
        """Coordinates in which the axis is linear (log10 on a log axis), scaled to 0..1."""
        values = np.log10(coords) if self.log else coords
        width = float(values.max() - values.min())
        return (values - values.min()) / width if width > 0 else values * 0.0

    def decorate(self, set_scale, set_label, set_ticks) -> None:
        """Scale, label and (categorical) ticks of this axis."""
        if self.log:
            set_scale("log")
        set_label(f"{self.name} (log scale)" if self.log else self.name)
        if self.choices is not None:
            set_ticks(range(len(self.choices)), [str(c) for c in self.choices])


def _colour_values(costs: np.ndarray) -> tuple[np.ndarray, str]:
    if _log_worthy(costs.tolist()):
        return np.log10(costs), "log10(cost)"
    return costs, "cost"


def _distinct_points(x: np.ndarray, y: np.ndarray, z: np.ndarray, flat: tuple) -> tuple[np.ndarray, ...]:
    """One point per distinct (x, y) (the mean of z there), in data and in flat coordinates."""
    groups: dict[tuple[float, float], list[int]] = {}
    for i, key in enumerate(zip(flat[0].tolist(), flat[1].tolist())):
        groups.setdefault(key, []).append(i)
    first = [rows[0] for rows in groups.values()]
    means = np.array([z[rows].mean() for rows in groups.values()])
    return x[first], y[first], means, flat[0][first], flat[1][first]


def _background(ax, axes: tuple[_Axis, _Axis], x: np.ndarray, y: np.ndarray, z: np.ndarray, norm) -> bool:
    """The interpolated cost under the points; False (nothing drawn) when the points do not span a surface."""
    flat = (axes[0].flat(x), axes[1].flat(y))
    px, py, pz, fx, fy = _distinct_points(x, y, z, flat)
    if len(pz) < MIN_CONTOUR_POINTS or float(pz.max() - pz.min()) <= 0:
        return False
    try:   # the Delaunay triangles of the flat coordinates, drawn at the data coordinates of the (log) axes
        triangles = Triangulation(fx, fy).triangles
        shown = Triangulation(px, py, triangles=triangles)
    except (ValueError, RuntimeError):   # collinear or too few distinct points: qhull finds no triangle
        return False
    levels = np.linspace(norm.vmin, norm.vmax, CONTOUR_LEVELS)
    ax.tricontourf(shown, pz, levels=levels, cmap=CMAP, norm=norm, alpha=0.45, zorder=1)
    return True


def _surface_trials(study) -> tuple[list[FrozenTrial], list[str]] | str:
    """The completed trials with both of the two most important parameters and those names, or why not."""
    trials = _enough_trials(study, MIN_SURFACE_TRIALS)
    if isinstance(trials, str):
        return trials
    ranked = _params_reason(trials) or _ranking(study)
    if isinstance(ranked, str):
        return ranked
    names = list(ranked)[:2]
    points = [t for t in trials if all(n in t.params for n in names)]
    if len(points) < MIN_SURFACE_TRIALS:
        return f"fewer than {MIN_SURFACE_TRIALS} completed trials with both {names[0]} and {names[1]}"
    return points, names


def _best_index(costs: np.ndarray, minimise: bool) -> int:
    return int(np.argmin(costs) if minimise else np.argmax(costs))


def surface_figure(study) -> Figure | str:
    """The cost surface over the two most important parameters, or why it cannot be drawn."""
    found = _surface_trials(study)
    if isinstance(found, str):
        return f"{found}: no surface"
    points, names = found
    axes = (_Axis.of(names[0], points), _Axis.of(names[1], points))
    x, y = axes[0].coords(points), axes[1].coords(points)
    costs = np.array([float(t.value) for t in points])
    colour, label = _colour_values(costs)
    norm = Normalize(float(colour.min()), float(colour.max()))
    fig, ax = _figure()
    ax.use_sticky_edges = False   # the contours would otherwise clip the outermost points in half
    _background(ax, axes, x, y, colour, norm)
    dots = ax.scatter(x, y, c=colour, cmap=CMAP, norm=norm, s=28, edgecolors="black", linewidths=0.5, zorder=3)
    fig.colorbar(dots, ax=ax, label=label)
    best = _best_index(costs, _minimise(study))
    ax.scatter([x[best]], [y[best]], marker="*", s=260, color="tab:red", edgecolors="black", zorder=4,
               label=f"best: trial {points[best].number}, cost {costs[best]:.4g}")
    axes[0].decorate(ax.set_xscale, ax.set_xlabel, ax.set_xticks)
    axes[1].decorate(ax.set_yscale, ax.set_ylabel, ax.set_yticks)
    ax.set_title(f"{study.study_name}: cost over {names[0]} and {names[1]}")
    ax.legend(loc="best")
    return fig


def _write(drawn: Figure | str, path: Path) -> Path | str:
    """Save the figure at path (then release it), or remove a stale file there and pass the reason on."""
    try:
        if isinstance(drawn, str):
            path.unlink(missing_ok=True)   # an older run's plot would contradict the reason
            return drawn
        drawn.savefig(path, dpi=DPI, format="png")
    except OSError as exc:
        raise PlotError(f"cannot write {path}: {exc.strerror or exc}; give the plots a writable directory") from exc
    finally:
        if isinstance(drawn, Figure):
            drawn.clear()
    return path


def save_plots(study, out_dir: Path) -> dict[str, Path | str]:
    """Write history.png, importances.png and surface.png into out_dir: for each, its path or why it was not drawn."""
    out_dir = Path(out_dir)
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise PlotError(f"cannot create {out_dir}: {exc.strerror or exc}; give the plots a writable directory") from exc
    builders = {"history": history_figure, "importances": importances_figure, "surface": surface_figure}
    return {name: _write(builders[name](study), out_dir / f"{name}.png") for name in PLOTS}
