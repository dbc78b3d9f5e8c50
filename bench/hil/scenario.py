"""Ride scenarios: named TOML files in bench/scenarios/, or any path.

A scenario says how a ride starts and what happens during it:

    description = "start tilted 5 deg, a push at 4 s"
    duration_s = 10.0            # optional, the CLI's --duration wins
    [initial]                    # optional: plant.InitialState fields in their units,
    pitch_deg = 5.0              #   angles also accepted in deg (pitch_deg, yaw_deg)
    speed_m_s = 0.0
    [[push]]                     # any number: a horizontal force on the chassis, given
    at_s = 4.0                   #   either as force_n (N) or as speed_change_m_s (the robot's
    speed_change_m_s = 0.15      #   whole mass times this speed change, spread over duration_s,
    duration_s = 0.1             #   so one scenario pushes a heavy and a light robot alike)
    height_m = 0.5               # optional, above the axle (default: the chassis COM)
    [[sensor_fault]]             # any number: "accel"/"gyro", "stuck"/"offset"/"dropout"
    sensor = "gyro"              #   in the plant's IMU samples (at both injection points)
    kind = "offset"
    t0_s = 2.0
    t1_s = 3.0
    offset_counts = [0, 200, 0]
    [[i2c_fault]]                # any number: the emulated chips on the I2C bus, at sensor
    chip = "gyro"                #   level only (bench ride --inject sensors): "gyro"/"accel"/
    kind = "nack"                #   "both"; "stuck" (data registers frozen), "nack" (address
    t0_s = 2.0                   #   not acknowledged), "bus_low" (SDA held low: the whole bus),
    t1_s = 2.2                   #   "dip" (a supply dip at t0_s, no t1_s); times in the chips'
                                 #   emulated time from power-on, some 5 ms ahead of the ride's
    [ground]
    slope_deg = 0.0
    contact = "rolling"          # or "penalty" (tyres can slip), "stand" (chassis held, wheels free)
    [imu]
    noise_scale = 1.0
    [params]                     # firmware parameters set before the ride (--set wins)
    FILTER = 1
    [link_faults]                # optional: damage the link (bench.faults.LinkFaults; --fault wins)
    flipped = 0.01               #   per byte: lost, flipped, doubled; delay_s; per written
    seed = 1                     #   frame: stall (with stall_s), stall_at_write; direction
    [calibrate]                  # optional: before the ride the robot is held on the stand at
    stand_deg = 0.0              #   stand_deg for hold_s while the firmware calibrates
    hold_s = 2.0                 #   (MAV_CMD_PREFLIGHT_CALIBRATION: gyro offset, level trim),
    gyro = true                  #   then released: the ride starts
    level = true
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import tomllib

from bench.errors import BenchError
from bench.link.faults import LinkFaultError, LinkFaults
from plant.disturbance import FAULT_KINDS, SENSORS

SCENARIO_DIR = Path(__file__).resolve().parent / "scenarios"
_TOP_KEYS = {"description", "duration_s", "initial", "push", "sensor_fault", "i2c_fault", "ground", "imu",
             "params", "link_faults", "calibrate"}
_I2C_FAULT_KEYS = {"chip", "kind", "t0_s", "t1_s"}
_CALIBRATE_KEYS = {"stand_deg", "hold_s", "gyro", "level"}
CALIBRATION_S = 1.0          # the firmware averages 100 samples at 100 Hz (firmware/core/calibration.h)
_INITIAL_KEYS = {"pitch_rad", "pitch_deg", "pitch_rate_rad_s", "speed_m_s", "yaw_rad", "yaw_deg",
                 "yaw_rate_rad_s", "x_m", "y_m"}
_PUSH_KEYS = {"at_s", "force_n", "speed_change_m_s", "duration_s", "height_m"}
_FAULT_KEYS = {"sensor", "kind", "t0_s", "t1_s", "offset_counts"}
CONTACTS = ("rolling", "penalty", "stand")
MIN_DURATION_S = 0.01        # one control step at the firmware's default LOOP_MS (10 ms)
MAX_DURATION_S = 1e6         # 11.6 days of simulated time: anything longer is a typo
DURATIONS = f"from {MIN_DURATION_S} s (one 10 ms control step) to {MAX_DURATION_S:.0f} s"
FLOAT32_MAX = 3.4028234663852886e38   # a parameter travels as a MAVLink float32 (PARAM_SET)
PARAM_VALUES = f"a finite number with |value| <= {FLOAT32_MAX:.8g} (a MAVLink float32)"


class ScenarioError(BenchError):
    """A scenario file that cannot be used; the message names the file and the key."""


@dataclass(frozen=True)
class Push:
    """A horizontal force on the chassis, along its heading, for duration_s from at_s.

    The force is force_n, or, with speed_change_m_s, the robot's whole mass times that
    speed change over duration_s (the impulse that would change a free robot's speed by it).
    """

    at_s: float
    duration_s: float
    force_n: float | None = None
    speed_change_m_s: float | None = None
    height_m: float | None = None

    def force_on(self, robot) -> float:
        """The push's force in N on this robot."""
        if self.force_n is not None:
            return self.force_n
        return robot.total_mass_kg * self.speed_change_m_s / self.duration_s


@dataclass(frozen=True)
class SensorFault:
    """A window [t0_s, t1_s) in which one sensor is stuck, offset or drops out."""

    sensor: str
    kind: str
    t0_s: float
    t1_s: float
    offset_counts: tuple[int, int, int] = (0, 0, 0)


@dataclass(frozen=True)
class BusFault:
    """A register-level fault of the emulated IMU chips (the harness's --i2c-fault) from t0_s to
    t1_s, or at t0_s for a "dip"; seconds of the chips' emulated time from power-on."""

    chip: str
    kind: str
    t0_s: float
    t1_s: float | None = None

    def harness_fault(self):
        """The SimHarness I2CFault of this fault."""
        from bench.sim.harness import I2CFault

        start_us = round(self.t0_s * 1e6)
        duration_us = 0 if self.t1_s is None else round(self.t1_s * 1e6) - start_us
        return I2CFault(self.kind, self.chip, start_us, duration_us)


@dataclass(frozen=True)
class Calibrate:
    """The user's calibration before the ride: held on the stand at stand_deg for hold_s."""

    stand_deg: float = 0.0
    hold_s: float = 2.0
    gyro: bool = True
    level: bool = True


@dataclass(frozen=True)
class Scenario:
    """Everything a ride needs besides the robot, the firmware and the seed."""

    name: str
    description: str = ""
    duration_s: float | None = None
    initial: dict[str, float] = field(default_factory=dict)
    pushes: tuple[Push, ...] = ()
    faults: tuple[SensorFault, ...] = ()
    bus_faults: tuple[BusFault, ...] = ()  # register-level: a sensor-level ride only
    slope_deg: float = 0.0
    contact: str = "rolling"
    noise_scale: float = 1.0
    params: dict[str, float] = field(default_factory=dict)
    link_faults: LinkFaults | None = None   # damage to the link (bench.link.faults), None for a clean one
    calibrate: Calibrate | None = None      # calibrate on the stand before the ride, None for no calibration

    def initial_state(self):
        """The plant's InitialState (degrees converted)."""
        from plant import InitialState

        values = dict(self.initial)
        for deg_key, rad_key in (("pitch_deg", "pitch_rad"), ("yaw_deg", "yaw_rad")):
            if deg_key in values:
                values[rad_key] = math.radians(values.pop(deg_key))
        return InitialState(**values)

    def apply(self, plant) -> None:
        """Register the pushes and sensor faults with a plant."""
        for push in self.pushes:
            plant.add_push(push.at_s, push.force_on(plant.robot), push.duration_s, push.height_m)
        for fault in self.faults:
            plant.add_sensor_fault(fault.sensor, fault.kind, fault.t0_s, fault.t1_s, fault.offset_counts)


def duration_ok(seconds: float) -> bool:
    """True when seconds can be a ride's duration (DURATIONS)."""
    return math.isfinite(seconds) and MIN_DURATION_S <= seconds <= MAX_DURATION_S


def param_ok(value: float) -> bool:
    """True when value can be sent as a firmware parameter (PARAM_VALUES)."""
    return math.isfinite(value) and abs(value) <= FLOAT32_MAX


def list_scenarios() -> list[str]:
    """Names of the scenarios shipped with the bench."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


def _resolve(name_or_path: str) -> Path:
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.exists():
        if not path.is_file():
            raise ScenarioError(f"scenario file {path} not found")
        return path
    shipped = SCENARIO_DIR / f"{name_or_path}.toml"
    if not shipped.is_file():
        raise ScenarioError(f"unknown scenario {name_or_path!r}: choose one of {', '.join(list_scenarios())} "
                            f"or give a .toml path")
    return shipped


def _check_keys(where: str, table: dict, allowed: set[str], required: set[str] = frozenset()) -> None:
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise ScenarioError(f"{where}: unknown key {unknown[0]!r} (allowed: {', '.join(sorted(allowed))})")
    missing = sorted(required - set(table))
    if missing:
        raise ScenarioError(f"{where}: missing {missing[0]!r}")


def _number(where: str, key: str, value) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ScenarioError(f"{where}: {key} must be a finite number, got {value!r}")
    return float(value)


def _choice(where: str, key: str, value, allowed: tuple[str, ...]) -> str:
    if value not in allowed:
        raise ScenarioError(f"{where}: {key} {value!r} is not one of {', '.join(allowed)}")
    return value


def _table(where: str, data: dict, key: str) -> dict:
    value = data.get(key, {})
    if not isinstance(value, dict):
        raise ScenarioError(f"{where}: {key} must be a table ([{key}] and its keys), got {value!r}")
    return value


def _tables(where: str, data: dict, key: str) -> list[dict]:
    value = data.get(key, [])
    if not isinstance(value, list) or not all(isinstance(table, dict) for table in value):
        raise ScenarioError(f"{where}: {key} must be an array of tables ([[{key}]] blocks), got {value!r}")
    return value


def _pushes(where: str, tables: list) -> tuple[Push, ...]:
    pushes = []
    for i, table in enumerate(tables):
        here = f"{where} [[push]] #{i + 1}"
        _check_keys(here, table, _PUSH_KEYS, {"at_s", "duration_s"})
        values = {k: _number(here, k, v) for k, v in table.items()}
        if ("force_n" in values) == ("speed_change_m_s" in values):
            raise ScenarioError(f"{here}: give exactly one of force_n (N) and speed_change_m_s (m/s, "
                                f"scaled by the robot's mass)")
        if values["duration_s"] <= 0:
            raise ScenarioError(
                f"{here}: duration_s must be > 0 (seconds the force lasts), got {values['duration_s']!r}"
            )
        pushes.append(Push(**values))
    return tuple(pushes)


def _offset_counts(where: str, value) -> tuple[int, int, int]:
    whole = isinstance(value, list) and len(value) == 3 and all(
        isinstance(c, int) and not isinstance(c, bool) or isinstance(c, float) and c.is_integer() for c in value)
    if not whole:
        raise ScenarioError(f"{where}: offset_counts must be 3 whole numbers of raw counts [x, y, z], got {value!r}")
    return tuple(int(c) for c in value)


def _faults(where: str, tables: list) -> tuple[SensorFault, ...]:
    faults = []
    for i, table in enumerate(tables):
        here = f"{where} [[sensor_fault]] #{i + 1}"
        _check_keys(here, table, _FAULT_KEYS, {"sensor", "kind", "t0_s", "t1_s"})
        t0_s, t1_s = _number(here, "t0_s", table["t0_s"]), _number(here, "t1_s", table["t1_s"])
        if t1_s <= t0_s:
            raise ScenarioError(f"{here}: t1_s must be after t0_s, got t0_s = {t0_s!r}, t1_s = {t1_s!r}")
        faults.append(SensorFault(_choice(here, "sensor", table["sensor"], SENSORS),
                                  _choice(here, "kind", table["kind"], FAULT_KINDS), t0_s, t1_s,
                                  _offset_counts(here, table.get("offset_counts", [0, 0, 0]))))
    return tuple(faults)


def _bus_faults(where: str, tables: list) -> tuple[BusFault, ...]:
    from bench.sim.harness import I2C_FAULT_CHIPS, I2C_FAULT_KINDS

    faults = []
    for i, table in enumerate(tables):
        here = f"{where} [[i2c_fault]] #{i + 1}"
        _check_keys(here, table, _I2C_FAULT_KEYS, {"chip", "kind", "t0_s"})
        kind = _choice(here, "kind", table["kind"], I2C_FAULT_KINDS)
        if kind != "dip" and "t1_s" not in table:
            raise ScenarioError(f"{here}: missing 't1_s' (a {kind} fault lasts from t0_s to t1_s)")
        chip = _choice(here, "chip", table["chip"], I2C_FAULT_CHIPS)
        t0_s = _number(here, "t0_s", table["t0_s"])
        t1_s = _number(here, "t1_s", table["t1_s"]) if "t1_s" in table else None
        if t0_s < 0 or (t1_s is not None and t1_s <= t0_s) or t0_s > MAX_DURATION_S:
            raise ScenarioError(f"{here}: t0_s must be >= 0 and t1_s after it, got t0_s = {t0_s!r}, t1_s = {t1_s!r}")
        if kind == "dip" and t1_s is not None:
            raise ScenarioError(f"{here}: a dip happens at t0_s: leave out t1_s")
        faults.append(BusFault(chip, kind, t0_s, t1_s))
    return tuple(faults)


def _read(path: Path) -> dict:
    try:
        return tomllib.loads(path.read_bytes().decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"{path}: not a UTF-8 TOML file ({exc.reason} at byte {exc.start})") from exc
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ScenarioError(f"{path}: {exc}") from exc


def _duration(where: str, value) -> float | None:
    if value is None:
        return None
    seconds = _number(where, "duration_s", value)
    if not duration_ok(seconds):
        raise ScenarioError(f"{where}: duration_s must be {DURATIONS}, got {value!r}")
    return seconds


def _noise_scale(where: str, value) -> float:
    scale = _number(where, "noise_scale", value)
    if scale < 0:
        raise ScenarioError(f"{where}: noise_scale must be >= 0 (1: the datasheet's noise), got {value!r}")
    return scale


def _param(where: str, key: str, value) -> float:
    number = _number(where, key, value)
    if not param_ok(number):
        raise ScenarioError(f"{where}: {key} must be {PARAM_VALUES}, got {value!r}")
    return number


def load_scenario(name_or_path: str) -> Scenario:
    """A shipped scenario by name, or a scenario file by path; ScenarioError when unusable."""
    path = _resolve(name_or_path)
    where = str(path)
    data = _read(path)
    _check_keys(where, data, _TOP_KEYS)
    initial = _table(where, data, "initial")
    _check_keys(f"{where} [initial]", initial, _INITIAL_KEYS)
    ground, imu, params = _table(where, data, "ground"), _table(where, data, "imu"), _table(where, data, "params")
    _check_keys(f"{where} [ground]", ground, {"slope_deg", "contact"})
    contact = _choice(f"{where} [ground]", "contact", ground.get("contact", "rolling"), CONTACTS)
    _check_keys(f"{where} [imu]", imu, {"noise_scale"})
    return Scenario(
        name=path.stem,
        description=str(data.get("description", "")),
        duration_s=_duration(where, data.get("duration_s")),
        initial={k: _number(f"{where} [initial]", k, v) for k, v in initial.items()},
        pushes=_pushes(where, _tables(where, data, "push")),
        faults=_faults(where, _tables(where, data, "sensor_fault")),
        bus_faults=_bus_faults(where, _tables(where, data, "i2c_fault")),
        slope_deg=_number(f"{where} [ground]", "slope_deg", ground.get("slope_deg", 0.0)),
        contact=contact,
        noise_scale=_noise_scale(f"{where} [imu]", imu.get("noise_scale", 1.0)),
        params={str(k): _param(f"{where} [params]", k, v) for k, v in params.items()},
        link_faults=_link_faults(where, _table(where, data, "link_faults") if "link_faults" in data else None),
        calibrate=_calibrate(f"{where} [calibrate]", _table(where, data, "calibrate")) if "calibrate" in data else None,
    )


def _flag(where: str, key: str, value) -> bool:
    if not isinstance(value, bool):
        raise ScenarioError(f"{where}: {key} must be true or false, got {value!r}")
    return value


def _calibrate(where: str, table: dict) -> Calibrate:
    _check_keys(where, table, _CALIBRATE_KEYS)
    stand_deg = _number(where, "stand_deg", table.get("stand_deg", 0.0))
    hold_s = _number(where, "hold_s", table.get("hold_s", 2.0))
    gyro, level = _flag(where, "gyro", table.get("gyro", True)), _flag(where, "level", table.get("level", True))
    if not CALIBRATION_S < hold_s <= 60.0:
        raise ScenarioError(f"{where}: hold_s must be more than the firmware's {CALIBRATION_S:g} s of averaging "
                            f"and at most 60 s, got {hold_s!r}")
    if abs(stand_deg) > 30.0:
        raise ScenarioError(f"{where}: stand_deg must be within +-30 deg (the level trim's range), got {stand_deg!r}")
    if not (gyro or level):
        raise ScenarioError(f"{where}: nothing to calibrate: set gyro or level to true")
    return Calibrate(stand_deg=stand_deg, hold_s=hold_s, gyro=gyro, level=level)


def _link_faults(where: str, table: dict | None) -> LinkFaults | None:
    if table is None:
        return None
    try:
        return LinkFaults.from_mapping(table, f"{where} [link_faults]")
    except LinkFaultError as exc:
        raise ScenarioError(str(exc)) from exc
