"""bench.tune.plots: the history, importances and surface PNGs of a study, on real in-memory optuna studies."""
from __future__ import annotations

import math
from pathlib import Path

import optuna
import pytest
from matplotlib.contour import ContourSet
from matplotlib.figure import Figure
from optuna.trial import TrialState

from bench.errors import BenchError
from bench.tune import plots

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
N_TRIALS = 20
PAPER_COST = 5.0


def study_of(objective, n_trials: int = N_TRIALS, *, failed: int = 3, name: str | None = None) -> optuna.Study:
    """A seeded in-memory study of `objective`, plus `failed` FAIL trials, one PRUNED and one RUNNING."""
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0), study_name=name)
    study.optimize(objective, n_trials=n_trials)
    for _ in range(failed):
        study.tell(study.ask(), state=TrialState.FAIL)
    if failed:
        study.tell(study.ask(), state=TrialState.PRUNED)
        study.ask()   # left RUNNING
    return study


def with_spread(trial, cost: float) -> float:
    trial.set_user_attr("spread", 0.1 * cost)
    return cost


def three_params(trial) -> float:
    """Q_ANGLE (log scale) dominates, PID_P matters a little, R_ANGLE not at all."""
    q = trial.suggest_float("Q_ANGLE", 1e-4, 1e-1, log=True)
    p = trial.suggest_float("PID_P", 0.0, 10.0)
    r = trial.suggest_float("R_ANGLE", 0.0, 1.0)
    return with_spread(trial, 100.0 * (math.log10(q) + 2.5) ** 2 + (p - 5.0) ** 2 / 5.0 + 0.0 * r + 1.0)


def two_params(trial) -> float:
    """Q_GYRO on a log scale and an integer PID_D."""
    q = trial.suggest_float("Q_GYRO", 1e-5, 1e-1, log=True)
    d = trial.suggest_int("PID_D", 0, 100)
    return with_spread(trial, (math.log10(q) + 3.0) ** 2 + (d - 40) ** 2 / 400.0 + 0.5)


def one_param(trial) -> float:
    return (trial.suggest_float("PID_I", 0.0, 10.0) - 3.0) ** 2


def assert_png(path, what: str) -> None:
    assert isinstance(path, Path) and path.is_file(), f"{what}: no file at {path!r}"
    assert path.read_bytes()[:8] == PNG_SIGNATURE, f"{what}: {path} does not start with the PNG signature"


def assert_all_drawn(info: dict, out_dir) -> None:
    assert set(info) == {"history", "importances", "surface"}, f"unexpected keys in save_plots' answer: {info}"
    for name, result in info.items():
        assert not isinstance(result, str), f"{name} was not drawn: {result!r}"
        assert result == out_dir / f"{name}.png", f"{name} written at {result}, not in {out_dir}"
        assert_png(result, name)


def assert_not_drawn(info: dict, name: str, reason_part: str, out_dir) -> None:
    result = info[name]
    assert isinstance(result, str), f"{name} was drawn ({result}) where a reason was expected"
    assert reason_part in result, f"{name}'s reason {result!r} does not mention {reason_part!r}"
    assert "\n" not in result, f"{name}'s reason is not one line: {result!r}"
    assert not (out_dir / f"{name}.png").exists(), f"{name}.png written although the plot was not drawn"


def labels(fig: Figure) -> list[str]:
    return [line.get_label() for line in fig.axes[0].get_lines()]


def test_three_parameters_with_paper_cost_writes_three_pngs(tmp_path):
    study = study_of(three_params)
    study.set_user_attr("paper_cost", PAPER_COST)
    out_dir = tmp_path / "new" / "plots"   # created, parents too
    assert_all_drawn(plots.save_plots(study, out_dir), out_dir)


def test_two_parameters_without_paper_cost_writes_three_pngs(tmp_path):
    study = study_of(two_params)
    assert "paper_cost" not in study.user_attrs, "the study was meant to lack paper_cost"
    assert_all_drawn(plots.save_plots(study, tmp_path), tmp_path)


def test_only_finite_complete_trials_count():
    study = study_of(three_params, failed=4)
    counted = plots.completed_trials(study)
    assert len(counted) == N_TRIALS, f"{len(counted)} trials counted, {N_TRIALS} COMPLETE in the study"
    assert all(t.state == TrialState.COMPLETE for t in counted), "a FAIL, PRUNED or RUNNING trial was counted"


def test_the_dominant_parameter_is_the_most_important():
    study = study_of(three_params)
    ranked = plots.param_importances(study)
    assert not isinstance(ranked, str), f"no importances: {ranked}"
    assert list(ranked)[0] == "Q_ANGLE", f"Q_ANGLE dominates the cost but the ranking is {ranked}"
    assert math.isclose(sum(ranked.values()), 1.0), f"importances not normalised: {ranked}"
    assert plots.most_important(study, k=1) == ["Q_ANGLE"], "most_important(k=1) disagrees with the ranking"
    assert plots.most_important(study) == list(ranked)[:2], "most_important(k=2) is not the top two of the ranking"


def test_surface_is_over_the_two_most_important_parameters():
    study = study_of(three_params)
    first, second = plots.most_important(study, k=2)
    fig = plots.surface_figure(study)
    assert isinstance(fig, Figure), f"no surface: {fig}"
    ax = fig.axes[0]
    assert first in ax.get_xlabel() and second in ax.get_ylabel(), \
        f"surface over {ax.get_xlabel()!r} x {ax.get_ylabel()!r}, the two most important are {first}, {second}"
    assert ax.get_xscale() == "log", "Q_ANGLE is searched on a log scale but its surface axis is linear"
    assert ax.get_yscale() == "linear", f"{second} is linear but its surface axis is {ax.get_yscale()}"
    assert any(isinstance(c, ContourSet) for c in ax.collections), "20 distinct points but no interpolated surface"
    assert any("best" in str(label) for label in labels(fig) + [c.get_label() for c in ax.collections]), \
        "the best trial is not marked on the surface"


def test_surface_of_collinear_points_falls_back_to_the_scatter(tmp_path):
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=0))
    for v in range(1, 11):
        study.enqueue_trial({"PID_P": float(v), "PID_D": float(v)})
    study.optimize(lambda t: t.suggest_float("PID_P", 0, 20) + t.suggest_float("PID_D", 0, 20) ** 2, n_trials=10)
    fig = plots.surface_figure(study)
    assert isinstance(fig, Figure), f"no surface for 10 collinear points: {fig}"
    assert not any(isinstance(c, ContourSet) for c in fig.axes[0].collections), \
        "collinear points cannot be triangulated, yet a contour was drawn"
    assert_png(plots.save_plots(study, tmp_path)["surface"], "surface of collinear points")


def test_history_has_the_paper_line_only_with_paper_cost():
    study = study_of(three_params)
    assert "paper" not in labels(plots.history_figure(study)), "a paper line without paper_cost"
    study.set_user_attr("paper_cost", PAPER_COST)
    fig = plots.history_figure(study)
    paper = [line for line in fig.axes[0].get_lines() if line.get_label() == "paper"]
    assert len(paper) == 1, f"one line labelled 'paper' expected, lines: {labels(fig)}"
    assert paper[0].get_linestyle() == "--", f"the paper line is {paper[0].get_linestyle()!r}, not dashed"
    assert list(paper[0].get_ydata()) == [PAPER_COST] * 2, f"the paper line is at {paper[0].get_ydata()}"
    assert "best so far" in labels(fig), f"no best-so-far line: {labels(fig)}"
    assert study.study_name in fig.axes[0].get_title(), "the history title does not name the study"


def test_history_cost_axis_is_log_only_over_decades():
    narrow = study_of(lambda t: 1.0 + t.suggest_float("x", 0.0, 5.0), failed=0)
    assert plots.history_figure(narrow).axes[0].get_yscale() == "linear", "log axis for costs within a decade"
    wide = study_of(lambda t: 10 ** t.suggest_float("x", -2.0, 3.0), failed=0)
    assert plots.history_figure(wide).axes[0].get_yscale() == "log", "linear axis for costs over 5 decades"


def test_empty_study_draws_nothing(tmp_path):
    info = plots.save_plots(optuna.create_study(), tmp_path / "out")
    for name in ("history", "importances", "surface"):
        assert_not_drawn(info, name, "no completed trial", tmp_path / "out")
    assert (tmp_path / "out").is_dir(), "the output directory was not created"


def test_study_of_failed_trials_only_draws_nothing(tmp_path):
    study = optuna.create_study()
    for _ in range(3):
        study.tell(study.ask(), state=TrialState.FAIL)
    info = plots.save_plots(study, tmp_path)
    for name in ("history", "importances", "surface"):
        assert_not_drawn(info, name, "no completed trial", tmp_path)


def test_one_completed_trial_draws_the_history_only(tmp_path):
    study = study_of(three_params, n_trials=1)
    study.set_user_attr("paper_cost", PAPER_COST)
    info = plots.save_plots(study, tmp_path)
    assert_png(info["history"], "history of one trial")
    assert_not_drawn(info, "importances", "fewer than 2 completed trials", tmp_path)
    assert_not_drawn(info, "surface", "fewer than 3 completed trials", tmp_path)


def test_single_parameter_study_has_no_importances_nor_surface(tmp_path):
    info = plots.save_plots(study_of(one_param), tmp_path)
    assert_png(info["history"], "history of a one-parameter study")
    assert_not_drawn(info, "importances", "one parameter", tmp_path)
    assert_not_drawn(info, "surface", "one parameter", tmp_path)


def test_constant_cost_has_no_importances(tmp_path):
    study = study_of(lambda t: t.suggest_float("a", 0, 1) * 0.0 + t.suggest_float("b", 0, 1) * 0.0 + 1.0, 10)
    info = plots.save_plots(study, tmp_path)
    assert_png(info["history"], "history of a constant cost")
    assert_not_drawn(info, "importances", "same cost", tmp_path)
    assert_not_drawn(info, "surface", "same cost", tmp_path)


def test_multi_objective_study_is_not_plotted(tmp_path):
    study = optuna.create_study(directions=["minimize", "minimize"])
    study.optimize(lambda t: (t.suggest_float("a", 0, 1), t.suggest_float("b", 0, 1)), n_trials=3)
    info = plots.save_plots(study, tmp_path)
    for name in ("history", "importances", "surface"):
        assert_not_drawn(info, name, "multi-objective", tmp_path)


def test_a_plot_not_drawn_removes_an_older_file(tmp_path):
    stale = tmp_path / "importances.png"
    stale.write_bytes(PNG_SIGNATURE)
    plots.save_plots(study_of(one_param, n_trials=3, failed=0), tmp_path)
    assert not stale.exists(), "an older importances.png was left next to a study that has none"


def test_same_study_same_bytes(tmp_path):
    study = study_of(three_params)
    study.set_user_attr("paper_cost", PAPER_COST)
    first = plots.save_plots(study, tmp_path / "a")
    second = plots.save_plots(study, tmp_path / "b")
    for name in first:
        assert first[name].read_bytes() == second[name].read_bytes(), f"{name}.png differs between two runs"


def test_unwritable_out_dir_raises_a_bench_error(tmp_path):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a directory")
    with pytest.raises(plots.PlotError, match="cannot create") as caught:
        plots.save_plots(study_of(one_param, n_trials=3, failed=0), blocker / "plots")
    assert isinstance(caught.value, BenchError), "PlotError is not a BenchError: the CLI would show a traceback"
