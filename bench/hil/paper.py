"""The paper's configuration as firmware parameters: its filter and PID verbatim, no speed hold.

Prasetio & Kurniawan (2015) report their optimum as Q_accelerometer 0.001, Q_gyroscope 0.05,
R 0.03, P 1790.005, I 0.129, D 96.881; K 1.5 and the guard 10 are its code's. The firmware
ships other defaults where the bench measured better ones (docs/results.md); these
overrides, applied under a scenario's own [params], restore the paper's controller
(`bench ride --paper`).
"""
from __future__ import annotations

PAPER_FILTER = {"Q_ANGLE": 0.001, "Q_GYRO": 0.05, "R_ANGLE": 0.03}
PAPER_PID = {"PID_P": 1790.005, "PID_I": 0.129, "PID_D": 96.881, "PID_K": 1.5, "PID_GUARD": 10}
PAPER = {**PAPER_FILTER, **PAPER_PID, "TRIM_RATE": 0}    # TRIM_RATE 0: setpoint 0, no speed hold
