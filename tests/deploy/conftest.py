"""Fixtures for the lab-image tests: the Dockerfile, the entry point, servers run from them.

The servers are the Dockerfile's own ENTRYPOINT/CMD with its ENV (see
benchmarks/load/harness.py), on a free loopback port.
"""

import importlib.util
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "benchmarks" / "load"))

import harness  # noqa: E402


def _load_entrypoint():
    spec = importlib.util.spec_from_file_location(
        "lab_entrypoint", REPO / "deploy" / "entrypoint.py"
    )
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="session")
def entrypoint():
    return _load_entrypoint()


@pytest.fixture(scope="session")
def dockerfile():
    return harness.read_dockerfile()


@pytest.fixture(scope="module")
def lab_server():
    """The image's command with the image's environment (port and origin moved)."""
    server = harness.LabServer()
    with server:
        yield server
    server.cleanup()
