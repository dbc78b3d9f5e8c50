"""The search space of `bench tune`, from the firmware's own parameter table.

The bounds, defaults and types come from the table in firmware/core/params.c, through the
host build of the firmware's core (params_info), so nothing is typed again here. A
parameter whose range spans decades is searched on a log scale: one whose table bounds are
both positive and SPAN_DECADES or more apart (searched over the whole range), or one whose
lower bound is 0 while its reference values (the firmware's default, the paper's) are all
positive and REF_HEADROOM or more times below its upper bound (the PID gains: 0..100,000),
searched from the references divided by `span` (default 100) to the references times `span`
within the table's upper bound: 0 has no place on a log scale. The others are searched over
the table's whole range.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from bench.errors import BenchError

SPAN = 100.0                # a gain's log-scale range: the reference values / SPAN .. * SPAN
SPAN_DECADES = 100.0        # bounds this far apart (max / min) make a log scale
REF_HEADROOM = 10.0         # with a lower bound of 0: the upper bound this far above the references
INTEGER_TYPES = (1, 3, 6)   # MAV_PARAM_TYPE UINT8, UINT16, INT32 (params.h)
FILTER_PARAMS = ("Q_ANGLE", "Q_GYRO", "R_ANGLE")
CONTROL_PARAMS = ("PID_P", "PID_I", "PID_D", "TRIM_RATE", "TRIM_BRAKE")
WHAT = {"filter": FILTER_PARAMS, "control": CONTROL_PARAMS, "all": FILTER_PARAMS + CONTROL_PARAMS}


class SpaceError(BenchError):
    """A parameter that cannot be searched: unknown to the firmware, or a range with no room."""


@dataclass(frozen=True)
class TableRow:
    """One row of the firmware's parameter table."""

    name: str
    units: str
    type: int
    default: float
    low: float
    high: float


@dataclass(frozen=True)
class Dimension:
    """One searched parameter: its range, scale and kind."""

    name: str
    low: float
    high: float
    log: bool
    integer: bool
    default: float

    def suggest(self, trial) -> float:
        """The trial's value for this parameter (optuna's suggest_*)."""
        if self.integer:
            return float(trial.suggest_int(self.name, int(self.low), int(self.high), log=self.log))
        return trial.suggest_float(self.name, self.low, self.high, log=self.log)

    def clip(self, value: float) -> float:
        """value moved into the range (a reference value outside it, e.g. with a narrow span)."""
        return min(self.high, max(self.low, value))


def firmware_table() -> dict[str, TableRow]:
    """The firmware's parameter table, by name, from the host build of its core."""
    import ctypes

    from bench.testing import core_lib

    lib = core_lib.load()
    rows = {}
    for index in range(lib.params_count()):
        info = core_lib.ParamsInfo()
        if lib.params_info(index, ctypes.byref(info)) != 0:
            raise SpaceError(f"the firmware's params_info({index}) failed: rebuild with make -C firmware/core host")
        name = info.name.decode()
        rows[name] = TableRow(name, info.units.decode(), info.type, info.default, info.min, info.max)
    return rows


def dimension(row: TableRow, references: tuple[float, ...] = (), span: float = SPAN) -> Dimension:
    """The search range of one table row, given the reference values it must contain."""
    if not (math.isfinite(span) and span > 1):
        raise SpaceError(f"span {span}: give a factor above 1 (the log-scale range is the references / span .. * span)")
    refs = [v for v in (row.default, *references) if math.isfinite(v)]
    positive = [v for v in refs if v > 0]
    log_by_bounds = row.low > 0 and row.high / row.low >= SPAN_DECADES
    log_by_refs = (row.low == 0 and bool(positive) and len(positive) == len(refs)
                   and row.high / max(positive) >= REF_HEADROOM)
    integer = row.type in INTEGER_TYPES
    if not (log_by_bounds or log_by_refs):
        if row.high <= row.low:
            raise SpaceError(f"{row.name}: the firmware's range {row.low:g}..{row.high:g} leaves nothing to search")
        return Dimension(row.name, row.low, row.high, False, integer, row.default)
    if log_by_bounds:
        return Dimension(row.name, row.low, row.high, True, integer, row.default)
    low = min(positive) / span      # 0 has no place on a log scale: the references set the floor
    high = min(row.high, max(positive) * span)
    return Dimension(row.name, low, high, True, integer, row.default)


def search_space(names: tuple[str, ...], references: dict[str, float] | None = None, span: float = SPAN,
                 table: dict[str, TableRow] | None = None) -> list[Dimension]:
    """The dimensions of `names`, each range containing the firmware's default and the reference."""
    table = table if table is not None else firmware_table()
    unknown = [n for n in names if n not in table]
    if unknown:
        raise SpaceError(f"unknown parameter {unknown[0]!r}: the firmware has {', '.join(table)}")
    if len(set(names)) != len(names):
        raise SpaceError(f"a parameter is named twice in {', '.join(names)}")
    references = references or {}
    return [dimension(table[n], (references[n],) if n in references else (), span) for n in names]
