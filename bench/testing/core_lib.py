"""ctypes view of the host-compiled firmware core: struct mirrors, prototypes, loader.

The mirrors must match the C structs; ``load()`` checks every size against
``core_abi_sizeof`` before any test runs.
"""
from __future__ import annotations

import ctypes as C
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
CORE_DIR = ROOT / "firmware" / "core"
LIB_PATH = ROOT / "firmware" / "build" / "host" / "libbalance_core.so"

ENKF_N_MAX = 32
ENKF_NOISE_MEAN, ENKF_NOISE_PLAIN = 0, 1   # enkf_noise_t: draws re-centred per step, plain draws
PARAM_COUNT = 25
PARAMS_VERSION = 4   # params.h: the EEPROM image layout


class ImuRaw(C.Structure):
    _fields_ = [(n, C.c_int16) for n in ("ax", "ay", "az", "gx", "gy", "gz")]


class ImuSi(C.Structure):
    _fields_ = [(n, C.c_float) for n in ("ax", "ay", "az", "gx", "gy", "gz")]


class KalmanParams(C.Structure):
    _fields_ = [(n, C.c_float) for n in ("q_angle", "q_gyro", "r_angle")]


class KalmanState(C.Structure):
    _fields_ = [(n, C.c_float) for n in ("angle", "bias", "p00", "p01", "p10", "p11")]


class Rng(C.Structure):
    _fields_ = [("state", C.c_uint32), ("left", C.c_uint8)]


class Clock64(C.Structure):
    _fields_ = [("now_us", C.c_uint64), ("last_us", C.c_uint32)]


class Enkf(C.Structure):
    _fields_ = [(n, C.c_float) for n in (
        "angle", "bias", "var_angle", "ref_a", "ref_b", "sum_u", "sum_v", "inv_n",
        "key_dt", "key_qa", "key_qg", "inv_dt", "sd_a", "sd_e", "beta", "inv_beta", "rn_scale",
        "shift_a", "shift_b", "c", "g")] + [
        ("u", C.c_float * ENKF_N_MAX), ("v", C.c_float * ENKF_N_MAX),
        ("rng", Rng), ("n", C.c_uint8), ("noise", C.c_uint8)]


class PidParams(C.Structure):
    _fields_ = [(n, C.c_float) for n in ("kp", "ki", "kd", "k", "guard")]


class PidState(C.Structure):
    _fields_ = [(n, C.c_float) for n in (
        "last_error", "integrated_error", "p_term", "i_term", "d_term", "output")]


class SpeedHoldParams(C.Structure):
    _fields_ = [(n, C.c_float) for n in ("rate_dps", "brake_deg", "limit_deg", "tau_s")]


class Params(C.Structure):
    _fields_ = [("kf", KalmanParams), ("pid", PidParams)] + [(n, C.c_float) for n in (
        "loop_ms", "filter", "enkf_n", "enkf_seed", "enkf_noise", "tilt_limit_deg", "tilt_resume_deg",
        "hil_timeout_ms", "telem_hz", "att_hz")] + [("hold", SpeedHoldParams)] + [
        (n, C.c_float) for n in ("cal_gyro_dps", "cal_pitch_deg", "raw_div")]


class ParamsInfo(C.Structure):
    _fields_ = [("name", C.c_char * 17), ("units", C.c_char * 12), ("type", C.c_uint8),
                ("default", C.c_float), ("min", C.c_float), ("max", C.c_float)]


class BalanceTelem(C.Structure):
    _fields_ = [(n, C.c_float) for n in (
        "accel_angle_rad", "gyro_rate_rad_s", "estimate_rad", "bias_rad_s", "angle_var_rad2",
        "p_term", "i_term", "d_term", "output", "setpoint_rad")]


class BalanceOut(C.Structure):
    _fields_ = [("pwm_left", C.c_int16), ("pwm_right", C.c_int16), ("flags", C.c_uint8),
                ("filter", C.c_uint8), ("telem", BalanceTelem)]


class SpeedHold(C.Structure):
    _fields_ = [(n, C.c_float) for n in ("speed", "trim_deg", "setpoint_rad", "gain", "key_dt", "key_tau")]


class Calibration(C.Structure):
    _fields_ = [(n, C.c_float) for n in ("sum_rate", "min_rate", "max_rate", "sum_angle", "min_angle", "max_angle")] + [
        ("count", C.c_uint8), ("what", C.c_uint8), ("status", C.c_uint8)]


class FilterUnion(C.Union):
    _fields_ = [("kf", KalmanState), ("enkf", Enkf)]


class Balance(C.Structure):
    _fields_ = [("f", FilterUnion), ("pid", PidState), ("hold", SpeedHold), ("estimate_rad", C.c_float),
                ("bias_rad_s", C.c_float), ("var_rad2", C.c_float), ("seed", C.c_float),
                ("filter", C.c_uint8), ("enkf_n", C.c_uint8), ("enkf_noise", C.c_uint8),
                ("tilt_off", C.c_bool), ("settling", C.c_bool)]


ABI = [ImuRaw, ImuSi, KalmanParams, KalmanState, Enkf, PidParams, PidState, Params,
       BalanceOut, Balance, ParamsInfo, Rng, Clock64, SpeedHoldParams, SpeedHold, Calibration]

P = C.POINTER
_SIGNATURES = {
    "imu_scale": (None, [P(ImuRaw), P(ImuSi)]),
    "imu_accel_pitch_rad": (C.c_float, [P(ImuSi)]),
    "imu_atan2": (C.c_float, [C.c_float, C.c_float]),
    "imu_gyro_pitch_rate": (C.c_float, [P(ImuSi)]),
    "kalman_init": (None, [P(KalmanState)]),
    "kalman_seed_predict": (None, [P(KalmanState), P(KalmanParams), C.c_float, C.c_float]),
    "kalman_seed_update": (None, [P(KalmanState), P(KalmanParams), C.c_float]),
    "kalman_seed_step": (C.c_float, [P(KalmanState), P(KalmanParams), C.c_float, C.c_float, C.c_float]),
    "kalman_textbook_predict": (None, [P(KalmanState), P(KalmanParams), C.c_float, C.c_float]),
    "kalman_textbook_update": (None, [P(KalmanState), P(KalmanParams), C.c_float]),
    "kalman_textbook_step": (C.c_float, [P(KalmanState), P(KalmanParams), C.c_float, C.c_float, C.c_float]),
    "rng_seed": (None, [P(Rng), C.c_uint32]),
    "rng_next32": (C.c_uint32, [P(Rng)]),
    "rng_byte": (C.c_uint8, [P(Rng)]),
    "rng_u16": (C.c_uint16, [P(Rng)]),
    "rng_normal": (C.c_float, [P(Rng)]),
    "rng_normal_of": (C.c_float, [C.c_uint8]),
    "enkf_init": (C.c_int, [P(Enkf), C.c_uint8, C.c_uint32, C.c_uint8]),
    "enkf_step": (C.c_float, [P(Enkf), P(KalmanParams), C.c_float, C.c_float, C.c_float]),
    "enkf_member_angle": (C.c_float, [P(Enkf), C.c_uint8]),
    "enkf_member_bias": (C.c_float, [P(Enkf), C.c_uint8]),
    "speed_hold_reset": (None, [P(SpeedHold)]),
    "speed_hold_step": (C.c_float, [P(SpeedHold), P(SpeedHoldParams), C.c_float, C.c_float]),
    "calibration_begin": (None, [P(Calibration), C.c_uint8]),
    "calibration_add": (C.c_int, [P(Calibration), C.c_float, C.c_float]),
    "calibration_result": (None, [P(Calibration), P(C.c_float), P(C.c_float)]),
    "pid_reset": (None, [P(PidState)]),
    "pid_step": (C.c_int, [P(PidState), P(PidParams), C.c_float, C.c_float]),
    "params_count": (C.c_uint8, []),
    "params_defaults": (None, [P(Params)]),
    "params_info": (C.c_int, [C.c_uint8, P(ParamsInfo)]),
    "params_index": (C.c_int16, [C.c_char_p]),
    "params_get": (C.c_float, [P(Params), C.c_uint8]),
    "params_set_index": (C.c_int, [P(Params), C.c_uint8, C.c_float]),
    "params_set": (C.c_int, [P(Params), C.c_char_p, C.c_float]),
    "params_status_text": (None, [C.c_int, C.c_char_p, C.c_size_t]),
    "params_crc16": (C.c_uint16, [C.c_char_p, C.c_size_t]),
    "params_encode": (C.c_size_t, [P(Params), C.c_char_p, C.c_size_t]),
    "params_decode": (C.c_int, [P(Params), C.c_char_p, C.c_size_t]),
    "balance_init": (None, [P(Balance), P(Params)]),
    "balance_step": (C.c_uint8, [P(Balance), P(Params), P(ImuRaw), C.c_float, P(BalanceOut)]),
    "clock64_start": (None, [P(Clock64), C.c_uint64, C.c_uint32]),
    "clock64_extend": (C.c_uint64, [P(Clock64), C.c_uint32]),
    "core_abi_sizeof": (C.c_uint16, [C.c_uint8]),
    "adler32_flash": (C.c_uint32, [C.c_void_p, C.c_uint16]),
}


def _build() -> None:
    res = subprocess.run(["make", "-C", str(CORE_DIR), "host"], capture_output=True, text=True)
    if res.returncode != 0:
        raise RuntimeError(f"make -C firmware/core host failed:\n{res.stdout}\n{res.stderr}")


def load() -> C.CDLL:
    """Build the host library, load it, declare the prototypes and check the struct sizes."""
    _build()
    lib = C.CDLL(str(LIB_PATH))
    for name, (res, args) in _SIGNATURES.items():
        fn = getattr(lib, name)
        fn.restype, fn.argtypes = res, args
    for i, cls in enumerate(ABI):
        assert lib.core_abi_sizeof(i) == C.sizeof(cls), (
            f"ctypes mirror {cls.__name__} is {C.sizeof(cls)} bytes, C says {lib.core_abi_sizeof(i)}: "
            "update bench/testing/core_lib.py")
    return lib


def kparams(q_angle=0.001, q_gyro=0.05, r_angle=0.03) -> KalmanParams:
    """A kalman_params_t (defaults = the paper's tuning)."""
    return KalmanParams(q_angle, q_gyro, r_angle)
