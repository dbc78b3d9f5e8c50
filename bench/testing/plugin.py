"""pytest plugin of the balancebot bench (registered through the pytest11 entry point).

Options (one group): --bench-target (sim, or a serial device / pyserial URL: the same
suite then runs on a real Nano flashed with the same build), --bench-baud,
--bench-firmware (the ELF simavr runs, or the image a board must run: a board that runs
another is refused before any test), --bench-flash (write that image onto the board first,
with avrdude through its bootloader), --bench-inject (where the `hil` fixture's rides meet the firmware
unless a test says: hil, or sensors for simavr's emulated I2C chips and motor pins).
Fixtures, layered: `bench_target` -> `firmware` (the ELF, built once per test run) ->
`link` (an open Link per test) -> `mav` (MAVLink on it, after HEARTBEAT);
`pymavlink_dialect` (the dialect installed for pymavlink's own tools); `plant_factory`
(a Plant per robot name) and `hil` (runs a scenario and returns the Ride: summary,
per-step log, recording; `inject="sensors"` rides it at sensor level); `sim_firmware`
(the ELF, and the test is skipped on a real board). A failed test keeps its recordings
under build/hil-recordings/ and names them in its report; a passed test's are removed.
Markers: `hardware` (needs a real board, skipped on sim), `sim` (needs the simulated
target: the harness's own options, emulated time, the plant's truth; skipped on a board).
"""
from __future__ import annotations

import os
import re
import shutil
from dataclasses import dataclass
from pathlib import Path

import pytest

from bench.link import DEFAULT_BAUD, Link
from bench.mavlink.mav import Mav
from bench.target import open_target


@dataclass(frozen=True)
class BenchTarget:
    """Where the tests run: `sim` or a device/URL, at a baud rate, with a firmware ELF for sim."""

    target: str
    baud: int
    firmware: Path | None

    @property
    def is_sim(self) -> bool:
        return self.target == "sim"


def pytest_addoption(parser: pytest.Parser) -> None:
    group = parser.getgroup("balancebot", "balancebot HIL bench")
    group.addoption("--bench-target", default="sim",
                    help="sim (firmware in simavr, default) or a serial device / pyserial URL of a real Nano")
    group.addoption("--bench-baud", type=int, default=DEFAULT_BAUD, help="UART baud rate of the firmware")
    group.addoption("--bench-firmware", default=None,
                    help="AVR ELF for the sim target, or the ELF/HEX a board must run (default: build it)")
    group.addoption("--bench-flash", action="store_true",
                    help="flash --bench-firmware (or the build) onto the --bench-target board before the tests")
    group.addoption("--bench-inject", choices=("hil", "sensors"), default="hil",
                    help="where the hil fixture's rides meet the firmware unless a test says: hil (samples over "
                         "the link, default) or sensors (simavr's emulated I2C chips and motor pins)")


def pytest_configure(config: pytest.Config) -> None:
    if config.getoption("--bench-inject") == "sensors" and config.getoption("--bench-target") != "sim":
        raise pytest.UsageError("--bench-inject sensors needs --bench-target sim: a real board reads its own IMU")
    if config.getoption("--bench-flash") and config.getoption("--bench-target") == "sim":
        raise pytest.UsageError("--bench-flash needs --bench-target DEVICE: the sim target loads the ELF itself")
    config.addinivalue_line("markers", "hardware: needs a real board on --bench-target; skipped on sim")
    config.addinivalue_line("markers", "sim: needs the simulated target (simavr); skipped on a real board")


def pytest_sessionstart(session: pytest.Session) -> None:
    """--bench-flash: the image onto the board, once (in the controller, not in each xdist worker)."""
    config = session.config
    if not config.getoption("--bench-flash") or hasattr(config, "workerinput"):
        return
    from bench.board.flash import flash_image
    from bench.board.session import expected_image
    from bench.errors import BenchError

    firmware = config.getoption("--bench-firmware")
    try:
        image = expected_image(Path(firmware) if firmware else None, config.getoption("--bench-baud"))
        flash_image(config.getoption("--bench-target"), image)
    except BenchError as exc:
        pytest.exit(f"--bench-flash: {exc}", returncode=pytest.ExitCode.USAGE_ERROR)


SKIP_ON_SIM = pytest.mark.skip(reason="needs a real board: run with --bench-target /dev/ttyUSB0")
SKIP_ON_BOARD = pytest.mark.skip(reason="needs the simavr target (--bench-target sim)")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    on_sim = config.getoption("--bench-target") == "sim"
    for item in items:
        if on_sim and "hardware" in item.keywords:
            item.add_marker(SKIP_ON_SIM)
        elif not on_sim and "sim" in item.keywords:
            item.add_marker(SKIP_ON_BOARD)


def _spin_s() -> float:
    """Link polling for rides: off under pytest-xdist, whose workers share the cores (a
    polling ride would take its harness's core), else the ride default."""
    from bench.hil.ride import DEFAULT_SPIN_S

    return 0.0 if os.environ.get("PYTEST_XDIST_WORKER") else DEFAULT_SPIN_S


@pytest.fixture(scope="session")
def bench_target(pytestconfig: pytest.Config) -> BenchTarget:
    """The target chosen on the command line."""
    firmware = pytestconfig.getoption("--bench-firmware")
    return BenchTarget(pytestconfig.getoption("--bench-target"), pytestconfig.getoption("--bench-baud"),
                       Path(firmware) if firmware else None)


@pytest.fixture(scope="session")
def firmware(bench_target: BenchTarget) -> Path | None:
    """The firmware ELF the sim target runs (built once per test run); None on a real board."""
    if not bench_target.is_sim:
        return None
    if bench_target.firmware is not None:
        return bench_target.firmware
    from bench.sim.harness import build_firmware

    return build_firmware(bench_target.baud)


@pytest.fixture(scope="session")
def pymavlink_dialect() -> str:
    """The dialect's name for pymavlink's own tools (mavutil, mavlogdump.py --dialect), installed beside
    pymavlink's dialects in this environment first (a no-op when it is already there)."""
    import protocol.build

    protocol.build.install_into_pymavlink()
    return protocol.DIALECT_NAME


@pytest.fixture
def sim_firmware(bench_target: BenchTarget, firmware: Path | None) -> Path:
    """The firmware ELF for tests that start harnesses of their own; skips the test on a real board."""
    if not bench_target.is_sim:
        pytest.skip("needs the simavr target (--bench-target sim)")
    return firmware


@pytest.fixture
def link(bench_target: BenchTarget, firmware: Path | None) -> Link:
    """An open Link to the firmware, closed (and its harness stopped) after the test."""
    opened = open_target(bench_target.target, baud=bench_target.baud, firmware=firmware)
    yield opened
    opened.close()


@pytest.fixture
def mav(link: Link) -> Mav:
    """MAVLink on the link, after the firmware's first HEARTBEAT."""
    endpoint = Mav(link)
    endpoint.wait_heartbeat()
    return endpoint


RECORDINGS_DIR = Path(__file__).resolve().parents[2] / "build" / "hil-recordings"


@pytest.fixture
def plant_factory():
    """Build a Plant: plant_factory(robot="seed", seed=1, **Plant options)."""
    import plant

    def build(robot: str = "seed", seed: int = 1, **options):
        return plant.Plant(plant.load_robot(robot), seed, **options)

    return build


def _recording_dir(nodeid: str) -> Path:
    return RECORDINGS_DIR / re.sub(r"[^A-Za-z0-9_.-]+", "_", nodeid)


@pytest.fixture
def hil(request, bench_target: BenchTarget, firmware: Path | None):
    """Run rides: hil(scenario="default", robot="seed", duration_s=None, overrides=None, seed=1,
    **more) -> Ride; `more` are other RideSpec fields (paper, link_faults, reply_timeout_s, inject:
    "hil" or "sensors", by default --bench-inject's)."""
    from bench.hil.ride import RideSpec, run_ride

    folder = _recording_dir(request.node.nodeid)
    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir(parents=True)
    request.node.hil_recordings = []

    def ride(scenario: str = "default", robot: str = "seed", duration_s: float | None = None,
             overrides: dict[str, float] | None = None, seed: int = 1, **more):
        record = folder / f"{len(request.node.hil_recordings)}-{Path(scenario).stem}-{Path(robot).stem}.tlog"
        request.node.hil_recordings.append(record)
        more.setdefault("spin_s", _spin_s())
        more.setdefault("inject", request.config.getoption("--bench-inject"))
        spec = RideSpec(target=bench_target.target, baud=bench_target.baud, firmware=firmware, robot=robot,
                        scenario=scenario, duration_s=duration_s, overrides=dict(overrides or {}), seed=seed,
                        record=record, **more)
        return run_ride(spec)

    yield ride
    report = getattr(request.node, "hil_call_report", None)
    if report is not None and report.passed:
        shutil.rmtree(folder, ignore_errors=True)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item: pytest.Item, call):
    outcome = yield
    report = outcome.get_result()
    recordings = getattr(item, "hil_recordings", None)
    if report.when == "call" and recordings is not None:
        item.hil_call_report = report
        if report.failed:
            report.sections.append(("hil recordings kept", "\n".join(str(p) for p in recordings)))
