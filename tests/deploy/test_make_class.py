"""``make class``: the lab image's entry point from a clone, for a class without Docker."""

import os
import shutil
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.skipif(shutil.which("make") is None, reason="no make")
def test_make_class_runs_the_images_entry_point_for_the_students_host():
    # under `make test` this is a sub-make: without the parent's flags, and with no
    # "Leaving directory" line after the command
    env = {k: v for k, v in os.environ.items() if k not in ("MAKEFLAGS", "MFLAGS", "MAKELEVEL")}
    out = subprocess.run(
        ["make", "-n", "--no-print-directory", "class", "HOST=lab.example.org", "PORT=5077"],
        cwd=REPO, env=env, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    line = out.stdout.strip().splitlines()[-1]
    # exec: Ctrl-C and SIGTERM reach the entry point (its supervisor), not a shell
    assert line.startswith("exec env ")
    assert "PANEL_PORT='5077'" in line
    assert "PANEL_ALLOW_WEBSOCKET_ORIGIN='lab.example.org:5077'" in line
    assert line.endswith("deploy/entrypoint.py")


@pytest.mark.skipif(shutil.which("make") is None, reason="no make")
def test_a_host_that_is_not_a_name_gets_the_entry_points_message():
    env = {k: v for k, v in os.environ.items() if k not in ("MAKEFLAGS", "MFLAGS", "MAKELEVEL")}
    out = subprocess.run(
        ["make", "--no-print-directory", "class", "HOST=bad host!", "PORT=5077"],
        cwd=REPO, env=env, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert out.returncode != 0
    assert "PANEL_ALLOW_WEBSOCKET_ORIGIN" in out.stderr and "host[:port]" in out.stderr


@pytest.mark.skipif(shutil.which("make") is None, reason="no make")
def test_make_class_without_a_host_says_who_can_connect():
    """Without HOST the origin is localhost: students' browsers are refused (a new user's
    trial: plots never came, the websocket answered 403). It says so before starting."""
    env = {k: v for k, v in os.environ.items() if k not in ("MAKEFLAGS", "MFLAGS", "MAKELEVEL")}
    env["PANEL_MAX_PROCS"] = "0"  # refused by the entry point: nothing is started
    out = subprocess.run(
        ["make", "--no-print-directory", "class", "PORT=5077"],
        cwd=REPO, env=env, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert "HOST=localhost: only a browser on this machine" in out.stderr
    assert "PANEL_MAX_PROCS" in out.stderr and out.returncode != 0
