"""`bench report`: the paper's experiments on the real firmware in simavr, as pictures.

Each figure is drawn from a source (OUT/FIGURE.json: its series, each with the tlog it was read
from) and written as OUT/FIGURE.png (matplotlib, Agg canvas); OUT/index.html shows them with the
tables and the firmware's build identity. Every series is read back from the ride's recording,
so a figure shows what the firmware did, not what the bench thinks it did:

- fig4: filter off against the paper's filter, the paper's controller from a 5 deg tilt: PWM;
- fig5: convergence from the zero start on the filter bench (stand at 5 deg, motors off),
  FILTER 1, 2 and 3, with the truth and the accelerometer;
- fig6 / fig7: the same for Q_GYRO 0.005 / 0.05 / 0.5 and R_ANGLE 0.003 / 0.03 / 0.3;
- fig8: the PID's response, the robot's true pitch from a 5 deg tilt and a push, the paper's
  controller against the firmware's default (its speed hold);
- noise: the title claim, each filter's error spread on the filter bench against the
  accelerometer's and the estimation bound.
"""
from __future__ import annotations

import html
import json
import math
import statistics
from dataclasses import asdict, dataclass, field
from pathlib import Path

from bench.errors import BenchError
from bench.hil.filter_bench import MOTORS_OFF, convergence
from bench.hil.paper import PAPER, PAPER_FILTER
from bench.hil.ride import RideSpec, run_ride
from bench.hil.runner import WARMUP_S, StepLog
from bench.hil.scenario import list_scenarios, load_scenario
from bench.mavlink.tlog import TlogReader
from bench.tools.results import HEADER, row

STAND = {**PAPER_FILTER, **MOTORS_OFF}      # the paper's filter bench: its Q and R, motors off
STAND_S = 10.0
FIG4_S = 3.0
FIG8_S = 10.0
PNG_DPI = 100


class ReportError(BenchError):
    """A ride of the report failed, or its output cannot be written."""


@dataclass
class Series:
    """One plotted line: its label, what it is, and where its values come from."""

    label: str
    kind: str               # "truth", "estimate", "accel", "pwm"
    tlog: str               # the recording, relative to the report's folder
    t_s: list[float] = field(default_factory=list)
    y: list[float] = field(default_factory=list)


@dataclass
class Bar:
    """One bar of the noise figure: a spread in degrees from a recording."""

    label: str
    tlog: str
    value: float


@dataclass
class Source:
    """What a figure is drawn from."""

    name: str
    title: str
    xlabel: str
    ylabel: str
    series: list[Series] = field(default_factory=list)
    bars: list[Bar] = field(default_factory=list)
    hline: tuple[str, float] | None = None      # a labelled horizontal line (the bound)
    table: list[dict] = field(default_factory=list)     # the figure's figures, one row per estimate


# -- the recordings --------------------------------------------------------------------------------------------------

def recorded(tlog: Path) -> dict[str, tuple[list[float], list[float]]]:
    """The series a figure can plot, read from a ride's recording: (time s, value) per kind, in
    degrees (pitch) or PWM counts; the firmware's answers after the last entry into HIL mode."""
    out: dict[str, tuple[list[float], list[float]]] = {k: ([], []) for k in ("truth", "estimate", "accel", "pwm")}
    for record in TlogReader(tlog):
        msg = record.msg
        kind = msg.get_type()
        if kind == "PLANT_TRUTH":
            _add(out["truth"], msg.time_usec, math.degrees(msg.pitch))
        elif kind == "BALANCE_STATE":
            _add(out["estimate"], msg.time_usec, math.degrees(msg.estimate))
            _add(out["accel"], msg.time_usec, math.degrees(msg.accel_angle))
        elif kind == "BALANCE_ACTUATOR":
            _add(out["pwm"], msg.time_usec, float(msg.pwm_left))
    return out


def _add(series: tuple[list[float], list[float]], time_usec: int, value: float) -> None:
    series[0].append(time_usec / 1e6)
    series[1].append(value)


def _ride(out: Path, name: str, scenario: str, duration_s: float, params: dict, robot: str, seed: int,
          firmware: Path | None):
    """One ride of the report, recorded as OUT/rides/NAME.tlog; its summary."""
    tlog = out / "rides" / f"{name}.tlog"
    spec = RideSpec(firmware=firmware, robot=robot, scenario=scenario, duration_s=duration_s, seed=seed,
                    overrides=params, record=tlog, spin_s=0.0)
    return run_ride(spec).summary, tlog


def _series(out: Path, tlog: Path, data: dict, kind: str, label: str) -> Series:
    t_s, y = data[kind]
    return Series(label, kind, str(tlog.relative_to(out)), t_s, y)


def convergence_row(series: Series) -> dict:
    """The Figure 5 figures of an estimate's series (bench.hil.filter_bench.convergence)."""
    log = StepLog(time_s=list(series.t_s), estimate_rad=[math.radians(v) for v in series.y])
    fig = convergence(log)
    return {"estimate": series.label, "t63 (s)": fig.t63_s, "overshoot (°)": fig.overshoot_deg,
            "settled within 0.5° (s)": fig.settle_s, "final (°)": fig.final_deg}


def _spread_deg(data: dict, kind: str) -> float:
    """The spread of `kind` (estimate or accel) about the truth after WARMUP_S, from recorded() data."""
    truth = dict(zip(*data["truth"]))
    errors = [v - truth[t] for t, v in zip(*data[kind]) if t >= WARMUP_S and t in truth]
    return statistics.pstdev(errors) if len(errors) > 1 else math.nan


# -- the experiments -------------------------------------------------------------------------------------------------

class Experiments:
    """The paper's experiments for one robot and seed, each ride recorded under OUT/rides."""

    def __init__(self, out: Path, robot: str, seed: int, firmware: Path | None, progress=None):
        self.out, self.robot, self.seed, self.firmware, self.progress = out, robot, seed, firmware, progress
        self.rides_done = 0
        self.total = self.RIDES
        self.summaries: dict[str, object] = {}
        self._recorded: dict[Path, dict] = {}       # each recording read once, several figures use it

    RIDES = 15      # fig4 2, fig5 3, fig6 3, fig7 3, fig8 2, noise 2 (FILTER 0, the EnKF's plain draws)

    def ride(self, name: str, scenario: str, duration_s: float | None, params: dict) -> Path:
        """One recorded ride; its tlog."""
        if self.progress is not None:
            self.progress(self.rides_done, self.total, name)
        summary, tlog = _ride(self.out, name, scenario, duration_s, params, self.robot, self.seed, self.firmware)
        self.summaries[name] = summary
        self.rides_done += 1
        return tlog

    def series(self, tlog: Path, kind: str, label: str) -> Series:
        """One series of a ride's recording (read once per report)."""
        return _series(self.out, tlog, self.recorded(tlog), kind, label)

    def recorded(self, tlog: Path) -> dict:
        """recorded(tlog), read once per report."""
        if tlog not in self._recorded:
            self._recorded[tlog] = recorded(tlog)
        return self._recorded[tlog]

    def fig4(self) -> Source:
        off = self.ride("fig4-filter-off", "tilt_forward", FIG4_S, {**PAPER, "FILTER": 0})
        on = self.ride("fig4-filter-on", "tilt_forward", FIG4_S, {**PAPER, "FILTER": 1})
        return Source("fig4", "Figure 4: the paper's controller from a 5° tilt, without and with the filter",
                      "time (s)", "PWM, left motor (-255..255)",
                      [self.series(off, "pwm", "filter off (FILTER 0)"),
                       self.series(on, "pwm", "the paper's filter (FILTER 1)")])

    def _stand(self, name: str, title: str, cases: list[tuple[str, dict]]) -> Source:
        tlogs = [(label, self.ride(f"{name}-{i}", "stand", STAND_S, {**STAND, **params}))
                 for i, (label, params) in enumerate(cases)]
        series = [self.series(tlogs[0][1], "truth", "truth (5° stand)"),
                  self.series(tlogs[0][1], "accel", "accelerometer angle")]
        estimates = [self.series(tlog, "estimate", label) for label, tlog in tlogs]
        return Source(name, title, "time (s)", "pitch (°)", series + estimates,
                      table=[convergence_row(e) for e in estimates])

    def fig5(self) -> Source:
        return self._stand("fig5", "Figure 5: the estimate from its zero start on the filter bench (5° stand)",
                           [("FILTER 1, the paper's filter", {"FILTER": 1}), ("FILTER 2, EnKF N=16",
                            {"FILTER": 2, "ENKF_N": 16}), ("FILTER 3, textbook KF", {"FILTER": 3})])

    def fig6(self) -> Source:
        return self._stand("fig6", "Figure 6: Q_gyro on the filter bench (FILTER 1)",
                           [(f"Q_GYRO {q:g}", {"FILTER": 1, "Q_GYRO": q}) for q in (0.005, 0.05, 0.5)])

    def fig7(self) -> Source:
        return self._stand("fig7", "Figure 7: R on the filter bench (FILTER 1)",
                           [(f"R_ANGLE {r:g}", {"FILTER": 1, "R_ANGLE": r}) for r in (0.003, 0.03, 0.3)])

    def fig8(self) -> Source:
        paper = self.ride("fig8-paper", "default", FIG8_S, dict(PAPER))
        default = self.ride("fig8-default", "default", FIG8_S, {})
        return Source("fig8", "Figure 8: the PID's response from a 5° tilt and a push at 3 s (true pitch)",
                      "time (s)", "pitch (°)",
                      [self.series(paper, "truth", "the paper's PID, no speed hold"),
                       self.series(default, "truth", "the firmware's default (speed hold)")])

    def noise(self) -> Source:
        cases = [("FILTER 1, the paper's filter", "fig5-0"), ("FILTER 3, textbook KF", "fig5-2"),
                 ("FILTER 2, EnKF N=16", "fig5-1")]
        tlogs = {label: self.out / "rides" / f"{name}.tlog" for label, name in cases}
        accel_tlog = self.ride("noise-accel", "stand", STAND_S, {**STAND, "FILTER": 0})
        plain = self.ride("noise-enkf-plain", "stand", STAND_S, {**STAND, "FILTER": 2, "ENKF_N": 16, "ENKF_NOISE": 1})
        tlogs["FILTER 2, EnKF N=16, plain draws"] = plain
        bars = [Bar("accelerometer alone (FILTER 0)", str(accel_tlog.relative_to(self.out)),
                    _spread_deg(self.recorded(accel_tlog), "estimate"))]
        bars += [Bar(label, str(t.relative_to(self.out)), _spread_deg(self.recorded(t), "estimate"))
                 for label, t in tlogs.items()]
        bound = self.summaries["fig5-0"].est_bound_deg
        return Source("noise", "The title claim: the error spread on the filter bench after 3 s (5° stand)",
                      "", "error spread about the truth (°)", bars=bars,
                      hline=("estimation bound", bound) if bound else None)


# -- the figures ----------------------------------------------------------------------------------------------------

COLOURS = {"truth": "black", "accel": "#9aa7b8"}


def draw(source: Source):
    """The matplotlib Figure of a source (Agg canvas; nothing global touched)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.ticker import NullFormatter

    figure = Figure(figsize=(8.0, 4.5))
    FigureCanvasAgg(figure)
    axes = figure.add_subplot()
    kinds = [series.kind for series in source.series]
    for series in source.series:
        width = 1.6 if series.kind == "truth" else 1.0
        colour = COLOURS.get(series.kind) if kinds.count(series.kind) == 1 else None   # a reference: its own colour
        axes.plot(series.t_s, series.y, label=series.label, linewidth=width, color=colour)
    if source.bars:
        labels = [bar.label for bar in source.bars]
        drawn = axes.barh(labels, [bar.value for bar in source.bars], color="#4c72b0")
        axes.bar_label(drawn, fmt="%.3f°", fontsize=8, padding=3)
        axes.set_xscale("log")
        axes.xaxis.set_minor_formatter(NullFormatter())     # the decades' labels only: no overlapping ones
        axes.invert_yaxis()
        axes.set_xlabel(source.ylabel)
    else:
        axes.set_xlabel(source.xlabel)
        axes.set_ylabel(source.ylabel)
    if source.hline is not None:
        label, value = source.hline
        axes.axvline(value, linestyle="--", color="red", label=f"{label} {value:.3f}°")
    axes.set_title(source.title, fontsize=10)
    axes.grid(True, alpha=0.3)
    axes.legend(fontsize=8)
    figure.tight_layout()
    return figure


def write_figure(out: Path, source: Source) -> Path:
    """OUT/NAME.json (the source) and OUT/NAME.png (drawn from it)."""
    (out / f"{source.name}.json").write_text(json.dumps(asdict(source)))
    png = out / f"{source.name}.png"
    draw(source).savefig(png, dpi=PNG_DPI)
    return png


def load_source(path: Path) -> Source:
    """A figure's source from its JSON."""
    data = json.loads(Path(path).read_text())
    return Source(name=data["name"], title=data["title"], xlabel=data["xlabel"], ylabel=data["ylabel"],
                  series=[Series(**s) for s in data["series"]], bars=[Bar(**b) for b in data["bars"]],
                  hline=tuple(data["hline"]) if data["hline"] else None, table=data.get("table", []))


# -- the whole report -----------------------------------------------------------------------------------------------

def hil_scenarios() -> list[str]:
    """The shipped scenarios a HIL-level ride can run (not those with faults of the I2C chips)."""
    return [name for name in list_scenarios() if not load_scenario(name).bus_faults]


def scenario_rows(experiments: Experiments) -> list[str]:
    """The default firmware on every shipped scenario a HIL ride can run (results.md's table rows)."""
    rows = []
    for name in hil_scenarios():
        experiments.ride(f"scenario-{name}", name, None, {})
        rows.append(row(name, "default", experiments.summaries[f"scenario-{name}"]))
    return rows


def build_identity(firmware: Path) -> dict:
    """What the firmware says of itself (AUTOPILOT_VERSION) and the image's SHA-256."""
    import hashlib

    from bench.mavlink.mav import Mav
    from bench.target import open_target

    with open_target("sim", firmware=firmware) as link:
        mav = Mav(link)
        mav.wait_heartbeat()
        others: list = []
        mav.command(mav.dialect.MAV_CMD_REQUEST_MESSAGE, mav.dialect.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                    keep_others=others)
        version = mav.recv_match(["AUTOPILOT_VERSION"], 2.0, keep_others=others)
        reply = version or next((m for m in others if m.get_type() == "AUTOPILOT_VERSION"), None)
    git = bytes(reply.flight_custom_version).split(b"\0")[0].decode(errors="replace") if reply else "-"
    return {"git": git, "sha256": hashlib.sha256(Path(firmware).read_bytes()).hexdigest()}


def write_index(out: Path, sources: list[Source], rows: list[str], identity: dict, robot: str, seed: int) -> Path:
    """OUT/index.html: the figures, the scenario table and the firmware's identity."""
    parts = [f"<h1>balancebot: the paper's experiments</h1><p>robot {html.escape(robot)}, seed {seed}; firmware "
             f"{html.escape(identity['git'])}, image SHA-256 <code>{identity['sha256']}</code></p>"]
    for source in sources:
        parts.append(f"<h2>{html.escape(source.title)}</h2><img src='{source.name}.png' alt='{source.name}'>"
                     f"{_dict_table(source.table)}<p>data: <a href='{source.name}.json'>{source.name}.json</a></p>")
    parts.append("<h2>The default firmware on every scenario</h2>" + _html_table(HEADER, rows))
    page = ("<!doctype html><html><head><meta charset='utf-8'><title>balancebot report</title><style>"
            "body{font-family:sans-serif;max-width:1000px;margin:auto} table{border-collapse:collapse;font-size:12px}"
            "td,th{border:1px solid #ccc;padding:2px 6px} img{max-width:100%}</style></head><body>"
            + "\n".join(parts) + "</body></html>")
    index = out / "index.html"
    index.write_text(page)
    return index


def _dict_table(rows: list[dict]) -> str:
    """rows (same keys) as an HTML table, numbers to 2 places, None as "never"; "" without rows."""
    if not rows:
        return ""

    def cell(value) -> str:
        if value is None:
            return "never"
        return f"{value:.2f}" if isinstance(value, float) else html.escape(str(value))

    head = "".join(f"<th>{html.escape(k)}</th>" for k in rows[0])
    body = "".join("<tr>" + "".join(f"<td>{cell(v)}</td>" for v in r.values()) + "</tr>" for r in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


def _html_table(header: str, rows: list[str]) -> str:
    def cells(line: str) -> list[str]:
        return [html.escape(c.strip()) for c in line.strip().strip("|").split("|")]

    head = "".join(f"<th>{c}</th>" for c in cells(header.splitlines()[0]))
    body = "".join("<tr>" + "".join(f"<td>{c}</td>" for c in cells(r)) + "</tr>" for r in rows)
    return f"<table><tr>{head}</tr>{body}</table>"


def report(out: Path, robot: str = "seed", seed: int = 1, firmware: Path | None = None, progress=None,
           scenarios: bool = True) -> dict:
    """Run the experiments, write every figure, its source and index.html into out; what was written."""
    from bench.link import DEFAULT_BAUD
    from bench.sim import build_firmware

    elf = Path(firmware) if firmware else build_firmware(DEFAULT_BAUD)
    try:
        (out / "rides").mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise ReportError(f"cannot write the report in {out}: {error.strerror}") from error
    experiments = Experiments(out, robot, seed, elf, progress)
    if scenarios:
        experiments.total += len(hil_scenarios())
    sources = [experiments.fig4(), experiments.fig5(), experiments.fig6(), experiments.fig7(), experiments.fig8(),
               experiments.noise()]
    pngs = {source.name: str(write_figure(out, source)) for source in sources}
    rows = scenario_rows(experiments) if scenarios else []
    index = write_index(out, sources, rows, build_identity(elf), robot, seed)
    if progress is not None:
        progress(experiments.total, experiments.total, "done")
    return {"out": str(out), "figures": pngs, "index": str(index), "scenarios": len(rows)}
