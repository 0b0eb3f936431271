"""Shared fixtures; also makes test/reference.py importable."""

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from fluid_ros import assembly, scenarios  # noqa: E402


@pytest.fixture(scope='session')
def paper() -> dict:
    return scenarios.load('paper')


@pytest.fixture(scope='session')
def paper_noise() -> dict:
    return scenarios.load('paper-noise')


@pytest.fixture(scope='session')
def model(paper):
    return assembly.model(paper)
