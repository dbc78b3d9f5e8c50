"""Reproducibility: one seed, one output stream."""

from __future__ import annotations

from plant_helpers import run

import plant

PWM_SEQUENCE = [(40 * ((k // 7) % 3 - 1), 30 * ((k // 5) % 3 - 1)) for k in range(60)]


def _ride(seed: int, **kwargs) -> list[plant.StepResult]:
    p = plant.Plant(plant.load_robot("seed"), seed=seed, initial_state=plant.InitialState(pitch_rad=0.02), **kwargs)
    return [p.sample()] + [p.step(left, right) for left, right in PWM_SEQUENCE]


def test_same_seed_gives_bit_identical_results():
    assert _ride(11) == _ride(11), "two plants with seed 11 and the same PWM produced different outputs"


def test_different_seed_gives_different_imu_noise():
    first, second = _ride(11), _ride(12)
    assert [r.imu for r in first[1:]] != [r.imu for r in second[1:]], "seeds 11 and 12 produced the same IMU samples"
    assert [r.truth for r in first[1:]] == [r.truth for r in second[1:]], (
        "the seed must only affect the sensors, not the physics"
    )


def test_reset_replays_the_same_run():
    p = plant.Plant(plant.load_robot("hobby"), seed=5)
    first = run(p, 30, 30, 0.2)
    p.reset()
    assert run(p, 30, 30, 0.2) == first, "reset() must restart physics and noise streams identically"
