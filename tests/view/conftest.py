"""Fixtures of the viewer tests: one real ride recording (the firmware in simavr), made once."""
from __future__ import annotations

from pathlib import Path

import pytest

RIDE_DURATION_S = 2.0


@pytest.fixture(scope="session")
def ride_recording(tmp_path_factory, bench_target, firmware) -> tuple[Path, int]:
    """A 2 s ride of the default scenario recorded to a tlog: (path, steps)."""
    if not bench_target.is_sim:
        pytest.skip("the viewer tests ride the simavr target")
    from bench.hil.ride import RideSpec, run_ride

    record = tmp_path_factory.mktemp("view-ride") / "ride.tlog"
    ride = run_ride(RideSpec(firmware=firmware, duration_s=RIDE_DURATION_S, record=record))
    return record, ride.summary.steps
