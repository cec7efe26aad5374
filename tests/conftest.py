"""Shared fixtures: the paper's muscle and chain."""

import os

import pytest

os.environ.setdefault("MPLBACKEND", "Agg")


@pytest.fixture
def muscle():
    from muscle_core import Muscle

    return Muscle()


@pytest.fixture
def chain():
    from muscle_core import Chain

    return Chain()
