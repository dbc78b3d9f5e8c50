"""`bench report`: the paper's figures from real rides. Each plotted series is checked against the
ride's recording (read here from the tlog, apart from the report's own reading), each figure
against its source, and the files against what a PNG and the index must be."""
from __future__ import annotations

import hashlib
import json
import math
import re
import struct
import subprocess
import sys
from pathlib import Path

import pytest

from bench.mavlink.tlog import TlogReader
from bench.tools.report import draw, load_source

FIGURES = ("fig4", "fig5", "fig6", "fig7", "fig8", "noise")
PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def report_dir(tmp_path_factory):
    from bench.link import DEFAULT_BAUD
    from bench.sim import build_firmware

    out = tmp_path_factory.mktemp("report")
    elf = build_firmware(DEFAULT_BAUD)
    proc = subprocess.run([sys.executable, "-m", "bench.cli", "report", "--out", str(out), "--firmware", str(elf),
                           "--json"], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, f"bench report failed (exit {proc.returncode}):\n{proc.stderr[-3000:]}"
    return out, json.loads(proc.stdout), elf


def from_tlog(tlog: Path, kind: str) -> tuple[list[float], list[float]]:
    """(time s, value) of one kind of series, as the firmware and the plant recorded it."""
    t_s, values = [], []
    for record in TlogReader(tlog):
        msg, name = record.msg, record.msg.get_type()
        if kind == "truth" and name == "PLANT_TRUTH":
            value = math.degrees(msg.pitch)
        elif kind in ("estimate", "accel") and name == "BALANCE_STATE":
            value = math.degrees(msg.estimate if kind == "estimate" else msg.accel_angle)
        elif kind == "pwm" and name == "BALANCE_ACTUATOR":
            value = float(msg.pwm_left)
        else:
            continue
        t_s.append(msg.time_usec / 1e6)
        values.append(value)
    return t_s, values


def png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data.startswith(PNG) and data[12:16] == b"IHDR", f"{path} is not a PNG"
    return struct.unpack(">II", data[16:24])


def test_every_figure_is_a_png_of_a_figure(report_dir):
    out, written, _ = report_dir
    assert set(written["figures"]) == set(FIGURES), f"figures written: {written['figures']}"
    for name in FIGURES:
        width, height = png_size(out / f"{name}.png")
        assert width >= 600 and height >= 300, f"{name}.png is {width}x{height}"


def test_every_series_is_the_ride_as_recorded(report_dir):
    out, _, _ = report_dir
    for name in FIGURES:
        for series in load_source(out / f"{name}.json").series:
            t_s, values = from_tlog(out / series.tlog, series.kind)
            assert len(values) >= 100, f"{name}: {series.label}: only {len(values)} values in {series.tlog}"
            assert series.t_s == t_s and series.y == values, (
                f"{name}: {series.label} differs from what {series.tlog} recorded")


def test_every_figure_plots_its_source(report_dir):
    out, _, _ = report_dir
    for name in FIGURES:
        source = load_source(out / f"{name}.json")
        lines = [line for line in draw(source).axes[0].get_lines() if line.get_label() in
                 {s.label for s in source.series}]
        assert [line.get_label() for line in lines] == [s.label for s in source.series], f"{name}: lines {lines}"
        for line, series in zip(lines, source.series):
            assert list(line.get_xdata()) == series.t_s and list(line.get_ydata()) == series.y, (
                f"{name}: the plotted {series.label} is not its source's")
        assert source.title.lower().startswith(("figure", "the title claim")), f"{name}: title {source.title!r}"
        assert source.ylabel and ("(" in source.ylabel), f"{name}: the axis has no unit: {source.ylabel!r}"


def test_the_noise_bars_are_the_recorded_spreads_and_the_bound(report_dir):
    out, _, _ = report_dir
    source = load_source(out / "noise.json")
    for bar in source.bars:
        truth = dict(zip(*from_tlog(out / bar.tlog, "truth")))
        errors = [v - truth[t] for t, v in zip(*from_tlog(out / bar.tlog, "estimate")) if t >= 3.0 and t in truth]
        mean = sum(errors) / len(errors)
        spread = math.sqrt(sum((e - mean) ** 2 for e in errors) / len(errors))
        assert bar.value == pytest.approx(spread, rel=1e-9), f"{bar.label}: {bar.value} against the recorded {spread}"
    values = {bar.label: bar.value for bar in source.bars}
    accel, kf = values["accelerometer alone (FILTER 0)"], values["FILTER 1, the paper's filter"]
    assert accel > 3 * kf, f"the paper's filter does not cut the accelerometer's noise: {values}"
    assert source.hline is not None and source.hline[1] < kf, f"the bound {source.hline} is not below the filters"


def test_the_index_shows_every_figure_the_table_and_the_firmware(report_dir):
    out, _, elf = report_dir
    page = (out / "index.html").read_text()
    for name in FIGURES:
        assert f"src='{name}.png'" in page, f"index.html does not show {name}.png"
    assert hashlib.sha256(elf.read_bytes()).hexdigest() in page, "index.html does not name the firmware image"
    assert re.search(r"firmware [0-9a-f]{8}", page), "index.html does not give the firmware's git hash"
    assert page.count("<tr>") >= 10, "the scenario table has fewer than 10 rows"
    assert page.count("<th>t63 (s)</th>") == 3, "figures 5-7 come without their convergence tables"


def test_the_convergence_tables_are_the_figure_5_measures(report_dir):
    out, _, _ = report_dir
    rows = load_source(out / "fig5.json").table
    assert [r["estimate"] for r in rows] == [s.label for s in load_source(out / "fig5.json").series
                                             if s.kind == "estimate"], f"rows {rows}"
    for r in rows:
        assert 0.15 <= r["t63 (s)"] <= 0.8 and r["settled within 0.5° (s)"] <= 3.0, f"Figure 5 figures: {r}"


@pytest.mark.parametrize(("args", "message"), [
    (("--robot", "nosuch"), "robot file .*nosuch.toml not found"),
    (("--seed", "-1"), "expected a whole number >= 0"),
])
def test_bad_options_are_one_line(tmp_path, args, message):
    proc = subprocess.run([sys.executable, "-m", "bench.cli", "report", "--out", str(tmp_path / "out"),
                           "--skip-scenarios", *args], capture_output=True, text=True, timeout=120)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1 and re.search(message, lines[0]), f"{args}: {proc.stderr}"


def test_an_out_that_is_a_file_is_refused_before_any_ride(tmp_path):
    taken = tmp_path / "taken"
    taken.write_text("not a folder")
    proc = subprocess.run([sys.executable, "-m", "bench.cli", "report", "--out", str(taken)],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2 and "is a file, not a directory" in proc.stderr, proc.stderr
    assert taken.read_text() == "not a folder", "the file given as --out was touched"
