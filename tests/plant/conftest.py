"""Fixtures for the plant tests."""

from __future__ import annotations

import pytest

import plant


@pytest.fixture(params=["seed", "hobby"])
def robot(request) -> plant.Robot:
    """Each shipped robot in turn."""
    return plant.load_robot(request.param)


@pytest.fixture
def seed_robot() -> plant.Robot:
    """The paper's robot."""
    return plant.load_robot("seed")
