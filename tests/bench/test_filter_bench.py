"""The filter bench's figures (bench.hil.filter_bench, bench.tools.filters) on synthetic step logs."""
from __future__ import annotations

import math
from types import SimpleNamespace

import pytest

from bench.hil.filter_bench import convergence
from bench.hil.runner import StepLog
from bench.tools.filters import CASES, row

DT = 0.01


def _log(estimates: list[float]) -> StepLog:
    log = StepLog()
    log.time_s = [i * DT for i in range(len(estimates))]
    log.estimate_rad = estimates
    return log


def test_a_first_order_rise_gives_its_time_constant_and_settle_time():
    final, tau = math.radians(6.0), 0.4
    est = [final * (1 - math.exp(-i * DT / tau)) for i in range(1000)]
    fig = convergence(_log(est))
    assert fig.t63_s == pytest.approx(tau, abs=DT), f"t63 {fig.t63_s} s for a {tau} s time constant"
    # within 0.5 deg of 6 deg: exp(-t / tau) < 0.5 / 6
    assert fig.settle_s == pytest.approx(-tau * math.log(0.5 / 6.0), abs=DT), f"settle {fig.settle_s} s"
    assert fig.overshoot_deg == pytest.approx(0.0, abs=1e-3) and fig.final_deg == pytest.approx(6.0, abs=1e-3)


def test_a_negative_tilt_converges_too():
    est = [-math.radians(4.0) * (1 - math.exp(-i * DT / 0.2)) for i in range(600)]
    fig = convergence(_log(est))
    assert fig.t63_s == pytest.approx(0.2, abs=DT) and fig.final_deg == pytest.approx(-4.0, abs=1e-3)


def test_an_estimate_that_leaves_the_band_at_the_end_never_settled():
    est = [math.radians(5.0)] * 999 + [math.radians(8.0)]
    assert convergence(_log(est)).settle_s is None, "the last step is outside the band: not settled"


def test_too_short_a_ride_is_refused():
    with pytest.raises(ValueError, match="at least 100 steps"):
        convergence(_log([0.0] * 50))


def test_a_row_has_the_cut_and_the_distance_to_the_bound():
    est = [math.radians(5.0) * (1 - math.exp(-i * DT / 0.4)) for i in range(1000)]
    summary = SimpleNamespace(est_std_deg=0.02, accel_std_deg=0.13, est_bound_deg=0.016, max_step_cycles=54321)
    line = row(CASES[2], summary, _log(est))
    cells = [c.strip() for c in line.strip("|").split("|")]
    assert cells[:5] == [CASES[2].label, "0.020", "0.130", "6.5x", "1.25"], f"row {line}"
    assert cells[-1] == "54,321", f"cycles cell of {line}"
