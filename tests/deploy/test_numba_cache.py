"""The image's numba cache (deploy/warm_numba_cache.py, run by the Dockerfile): after it,
a fresh process makes the dashboard's first run without compiling anything."""

import json
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
SCRIPT = REPO / "deploy" / "warm_numba_cache.py"

# the dashboard's own first compute (a worker process's start), compilations counted
FIRST_COMPUTE = """
import json, sys
sys.path.insert(0, "app")
from numba.core import event
from muscle_core import kernels
from muscle_core.chain import Chain
from muscle_core.muscle import Muscle
from muscle_dashboard import runner
with event.install_recorder("numba:compile") as rec:
    kernels.warm()
    out = runner.compute(runner.Snapshot.of(0, Muscle(), Chain()))
print(json.dumps({"compiled": sum(1 for _, e in rec.buffer if e.is_start), "error": out.error}))
"""


def _run(args, cache: Path | None) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "MUSCLE_CORE_JIT")}
    if cache is not None:
        env["NUMBA_CACHE_DIR"] = str(cache)
    return subprocess.run(
        [sys.executable, *args], cwd=REPO, env=env, capture_output=True, text=True, timeout=600
    )


def test_a_warmed_cache_leaves_nothing_to_compile(tmp_path):
    cache = tmp_path / "numba"
    cold = _run([str(SCRIPT)], cache)
    assert cold.returncode == 0, cold.stderr
    first = json.loads(cold.stdout.strip().splitlines()[-1])
    assert first["compiled"] > 0 and all(r["ok"] for r in first["runs"]), first
    assert any(cache.rglob("*.nbi")), "no cache index written"
    again = json.loads(_run([str(SCRIPT)], cache).stdout.strip().splitlines()[-1])
    assert again["compiled"] == 0, again
    dashboard = _run(["-c", FIRST_COMPUTE], cache)
    assert dashboard.returncode == 0, dashboard.stderr
    assert json.loads(dashboard.stdout.strip().splitlines()[-1]) == {"compiled": 0, "error": None}


def test_without_a_cache_directory_it_refuses():
    out = _run([str(SCRIPT)], None)
    assert out.returncode == 2 and "NUMBA_CACHE_DIR" in out.stderr
