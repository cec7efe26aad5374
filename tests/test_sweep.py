"""Stability maps (muscle_core.sweep, ``muscle-core sweep``).

The closed-form growth rate is checked against the full damped spectrum (on a 6-D grid
too) and against dense eigenvalues of the chain's own Jacobian; the map's
stable/unstable boundary against Muscle.dips() and Muscle.critical_chi(); the ensembles
against the paper's Fig. 3, against a real Dask cluster (one scheduler and two worker
processes started here), and against Ctrl-C in a running sweep.
"""

import json
import math
import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from muscle_core import Chain, Muscle, simulate
from muscle_core.chain import ChainODE
from muscle_core.cli import main
from muscle_core.integrate import LBAND, UBAND
from muscle_core.stability import (
    SPLIT_FACTOR,
    damped_spectrum,
    linear_coefficients,
    report,
    verdict,
)
from muscle_core.sweep import (
    ENSEMBLE_VARIABLES,
    ensemble_map,
    linear_map,
    load,
    max_growth_rate,
    parse_grid,
    parse_seeds,
    save,
    stability_map,
    undamped_growth_rate,
)

FAMILIES = ["sfu", "degroote2016", "thelen2003"]
BIN = Path(sys.executable).parent


def random_chains(n, seed=1):
    """Chains over the whole grid space, including the awkward corners: a = 0 (no
    damping), tiny a (complex modes), sfu near 1.7 (F_A < 0: negative damping)."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        fam = FAMILIES[i % 3]
        act = [0.0, 1e-7, 1.0, float(rng.uniform(0, 1))][i % 4]
        lam = float(rng.uniform(0.45, 1.75)) if i % 7 else 1.705
        mu = Muscle(
            curves=fam,
            activation=act,
            chi_bm=float(rng.choice([0.0, rng.uniform(0, 0.01), rng.uniform(0, 1)])),
            kappa_ratio=float(rng.uniform(0.5, 50)),
        )
        seg = int(np.exp(rng.uniform(np.log(3), np.log(3000))))
        out.append(Chain(mu, lambda_m=lam, segments=seg))
    return out


def dense_jacobian(chain):
    """The integrator's analytic Jacobian at the uniform state, as a dense matrix."""
    ode = ChainODE(chain)
    ab = ode.jac_banded(0.0, np.zeros(ode.size))
    m = ode.size
    J = np.zeros((m, m))
    for j in range(m):
        for i in range(max(0, j - UBAND), min(m, j + LBAND + 1)):
            J[i, j] = ab[UBAND + i - j, j]
    return J


def point_of(ds, chain):
    mu = chain.muscle
    sel = {
        "curves": mu.curves,
        "segments": chain.segments,
        "activation": mu.activation,
        "kappa_ratio": mu.kappa_ratio,
        "chi_bm": mu.chi_bm,
        "lambda_m": chain.lambda_m,
    }
    return ds.sel({k: v for k, v in sel.items() if k in ds.dims})


# ---------------------------------------------------------------------------------------
# the closed form
# ---------------------------------------------------------------------------------------
def test_closed_form_equals_max_over_the_full_damped_spectrum():
    regimes = set()
    for chain in random_chains(240):
        lc = linear_coefficients(chain)
        full = damped_spectrum(chain)
        want = float(full.real.max())
        got, mode = max_growth_rate(
            lc.stiffness, lc.damping, lc.node_mass, lc.segment_length, lc.segments
        )
        assert abs(float(got) - want) <= 1e-9 * abs(want) + 1e-12, (chain.param.values(), got)
        # the reported mode carries the maximum
        k = int(mode)
        assert k in (1, chain.segments - 1)
        regimes.add((lc.stiffness < 0, lc.damping > 0, bool(np.any(full.imag != 0))))
        und = undamped_growth_rate(lc.stiffness, lc.node_mass, lc.segment_length, lc.segments)
        from muscle_core.stability import undamped_spectrum

        assert float(und) == pytest.approx(float(undamped_spectrum(chain).real.max()), rel=1e-12)
    # the sample covered the dip, complex (oscillating) modes and negative damping
    assert (True, True, False) in regimes
    assert (False, True, True) in regimes
    assert any(not d for _, d, _ in regimes)


@pytest.mark.parametrize(
    "curves,lam,act,chi,seg",
    [
        ("sfu", 1.15, 1.0, 0.0, 17),  # on the dip
        ("sfu", 0.85, 1.0, 0.0, 5),  # ascending limb
        ("sfu", 1.45, 1.0, 0.0, 40),
        ("sfu", 1.705, 1.0, 0.0, 9),  # F_A < 0: negative damping
        ("degroote2016", 1.2, 0.3, 0.0005, 12),
        ("thelen2003", 0.9, 1e-7, 0.002, 5),  # complex modes, slowest is k = 1
        ("thelen2003", 1.2, 0.0, 0.0, 3),  # no damping at all
    ],
)
def test_growth_rate_matches_dense_jacobian_eigenvalues(curves, lam, act, chi, seg):
    chain = Chain(Muscle(curves=curves, activation=act, chi_bm=chi), lambda_m=lam, segments=seg)
    ev = np.linalg.eigvals(dense_jacobian(chain))
    ds = linear_map(
        {"curves": [curves], "lambda_m": [lam], "activation": [act], "chi_bm": [chi],
         "segments": [seg]}
    )  # fmt: skip
    got = float(point_of(ds, chain)["growth_rate"])
    want = float(ev.real.max())
    assert got == pytest.approx(want, rel=1e-7, abs=1e-9)
    assert bool(point_of(ds, chain)["stable"]) == (want < -1e-9)


def test_six_dimensional_grid_matches_the_full_spectrum_at_random_points():
    base = Chain(Muscle(nu=0.45, lame="standard", f0=800.0, eps0=7.0, length=0.2))
    axes = {
        "curves": FAMILIES,
        "segments": [3, 17, 250],
        "activation": [0.0, 0.35, 1.0],
        "kappa_ratio": [0.7, 5.0, 40.0],
        "chi_bm": [0.0, 0.0015, 0.3, 1.0],
        "lambda_m": np.linspace(0.42, 1.78, 23),
    }
    ds = linear_map(axes, base)
    assert ds["growth_rate"].dims == (
        "curves", "segments", "activation", "kappa_ratio", "chi_bm", "lambda_m"
    )  # fmt: skip
    rng = np.random.default_rng(7)
    for _ in range(60):
        pick = {k: v[int(rng.integers(len(v)))] for k, v in axes.items()}
        m = Muscle(
            curves=pick["curves"], activation=float(pick["activation"]),
            kappa_ratio=float(pick["kappa_ratio"]), chi_bm=float(pick["chi_bm"]),
            nu=0.45, lame="standard", f0=800.0, eps0=7.0, length=0.2,
        )  # fmt: skip
        pt = ds.sel(pick)
        chain = Chain(m, lambda_m=float(pick["lambda_m"]), segments=int(pick["segments"]))
        # thelen2003's kinked F_V: the bounds are the two one-sided spectra
        sides = [damped_spectrum(chain, side=s).real.max() for s in ("shortening", "lengthening")]
        for name, want in (("growth_rate_lower", min(sides)), ("growth_rate_upper", max(sides))):
            assert float(pt[name]) == pytest.approx(want, rel=1e-9, abs=1e-12)
        if sides[0] == sides[1]:
            assert float(pt["growth_rate"]) == pytest.approx(sides[0], rel=1e-9, abs=1e-12)
        else:
            assert min(sides) <= float(pt["growth_rate"]) <= max(sides)
            rep = report(chain).growth_rate_predicted
            assert float(pt["growth_rate"]) == pytest.approx(rep, rel=1e-9, abs=1e-12)


# ---------------------------------------------------------------------------------------
# the boundary of the linear map
# ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("curves", FAMILIES)
def test_map_boundary_is_the_dip_and_the_critical_chi(curves):
    m = Muscle(curves=curves)
    crit = m.critical_chi()
    dips = m.dips()
    assert crit.chi > 0 and crit.stretch is not None
    lam = np.union1d(np.linspace(0.45, 1.75, 521), [crit.stretch])
    chi = np.union1d(np.linspace(0.0, 2 * crit.chi, 101), crit.chi * np.array([1 - 1e-6, 1 + 1e-6]))
    ds = linear_map({"lambda_m": lam, "chi_bm": chi}, Chain(m))
    unstable = ds["growth_rate"].values > 0  # (chi, lambda); K = 0 exactly is marginal

    # chi_BM = 0: unstable exactly on the dips and where damping is negative (a F_A < 0)
    near_edge = np.zeros(lam.size, bool)
    in_dip = np.zeros(lam.size, bool)
    for lo, hi in dips:
        in_dip |= (lam > lo) & (lam < hi)
        near_edge |= (np.abs(lam - lo) < 1e-6) | (np.abs(lam - hi) < 1e-6)
    negative_damping = m.damping(lam) < 0
    want = in_dip | negative_damping
    ok = ~near_edge
    np.testing.assert_array_equal(unstable[0, ok], want[ok])

    # on lambda >= 1 every dip is gone once chi_BM exceeds the critical value ...
    cols = (lam >= 1.0) & ~negative_damping
    above = chi > crit.chi * (1 + 1e-9)
    assert not unstable[np.ix_(above, cols)].any()
    # ... and not before: just below it, the binding stretch is still unstable
    j = int(np.flatnonzero(lam == crit.stretch)[0])
    i_below = int(np.flatnonzero(chi == crit.chi * (1 - 1e-6))[0])
    assert unstable[i_below, j]
    # below lambda = 1 the base material is zero: no chi_BM removes that part of a dip
    for lo, hi in crit.unremovable:
        inside = (lam > lo + 1e-6) & (lam < hi - 1e-6)
        assert unstable[:, inside].all()


@pytest.mark.parametrize("curves", FAMILIES)
def test_stability_map_for_the_dashboard(curves):
    chain = Chain(Muscle(curves=curves, activation=0.8), segments=9)
    sm = stability_map(chain)
    assert sm.growth_rate.shape == (sm.chi_bm.size, sm.lambda_m.size) == (61, 121)
    assert sm.segments == 9
    np.testing.assert_array_equal(sm.stable, sm.growth_rate < 0)
    # a row is one chi_BM: compare one point with the full spectrum
    i, j = 10, 60
    c = Chain(
        Muscle(curves=curves, activation=0.8, chi_bm=float(sm.chi_bm[i])),
        lambda_m=float(sm.lambda_m[j]), segments=9,
    )  # fmt: skip
    sides = [damped_spectrum(c, side=s).real.max() for s in ("shortening", "lengthening")]
    if sm.growth_rate_bounds is None:  # smooth at e = 0: one damped spectrum
        assert sides[0] == sides[1]
        assert sm.growth_rate[i, j] == pytest.approx(damped_spectrum(c).real.max(), rel=1e-9)
    else:  # kinked: the one-sided spectra bound the piecewise-linear chain's rate
        lower, upper = sm.growth_rate_bounds
        assert lower[i, j] == pytest.approx(min(sides), rel=1e-9)
        assert upper[i, j] == pytest.approx(max(sides), rel=1e-9)
        assert sm.growth_rate[i, j] == pytest.approx(report(c).growth_rate_predicted, rel=1e-9)
    ref = Muscle(curves=curves, activation=0.8)
    assert sm.dips == ref.dips()
    assert sm.critical_chi == ref.critical_chi().chi
    # the neutral curves: dF/dl = 0 on them, and their top on lambda >= 1 is critical chi
    tops = []
    for lam_c, chi_c in sm.neutral:
        on = (lam_c >= 1.0) & (chi_c > 0) & (chi_c < 1)
        for x, c_star in zip(lam_c[on][::40], chi_c[on][::40], strict=True):
            k = Muscle(curves=curves, activation=0.8, chi_bm=float(c_star)).stiffness(x)
            assert abs(float(k)) / ref.f0 < 1e-9
        assert np.all(chi_c[lam_c < 1.0] == 1.0)
        if on.any():
            tops.append(chi_c[on].max())
    assert max(tops) == pytest.approx(sm.critical_chi, rel=1e-5)


# ---------------------------------------------------------------------------------------
# datasets, files, grids
# ---------------------------------------------------------------------------------------
def test_dataset_coordinates_attrs_and_files(tmp_path):
    import pandas as pd

    base = Chain(Muscle(nu=0.49, eps0=6.0), t_end=3.0)
    ds = linear_map({"lambda_m": [0.8, 1.1, 1.4], "curves": ["sfu", "thelen2003"]}, base)
    assert ds["growth_rate"].dims == ("curves", "lambda_m")
    assert list(ds["curves"].values) == ["sfu", "thelen2003"]
    # fixed grid parameters are scalar coordinates, other settings attrs
    assert float(ds["chi_bm"]) == 0.0 and int(ds["segments"]) == 17
    assert ds.attrs["nu"] == 0.49 and ds.attrs["eps0"] == 6.0 and ds.attrs["t_end"] == 3.0
    assert ds["growth_rate"].attrs["units"] == "1/s"

    nc = save(ds, tmp_path / "map.nc")
    back = load(nc)
    for v in ("growth_rate", "growth_rate_undamped", "slope", "damping", "mode", "stable"):
        np.testing.assert_array_equal(back[v].values, ds[v].values)
    assert back["stable"].dtype == bool
    assert back.attrs["nu"] == 0.49 and back.attrs["lame"] == "paper"
    assert list(back["curves"].values) == ["sfu", "thelen2003"]

    csv = save(ds, tmp_path / "map.csv")
    frame = pd.read_csv(csv, comment="#")
    assert len(frame) == 6
    row = frame[(frame.curves == "thelen2003") & np.isclose(frame.lambda_m, 1.1)]
    assert float(row.growth_rate.iloc[0]) == pytest.approx(
        float(ds["growth_rate"].sel(curves="thelen2003", lambda_m=1.1)), rel=1e-12
    )
    assert "# nu: 0.49" in csv.read_text().splitlines()[:40]


@pytest.mark.parametrize(
    "spec,message",
    [
        ("lambda_m=0.5:3:10", "--grid lambda_m must be a number in [0.4, 1.8]; got"),
        ("chi_bm=0:2:3", "--grid chi_bm must be a number in [0, 1]; got 2"),
        ("segments=3:10:4", "--grid segments must be whole numbers"),
        ("segments=2,5", "--grid segments must be a whole number in [3, "),
        ("curves=sfu,hill", "--grid curves must be one of sfu, degroote2016, thelen2003"),
        ("activation=0:1:0", "--grid activation COUNT must be a whole number in [1, 10000000]"),
        ("kappa_ratio=0,1", "--grid kappa_ratio must be a number in (0, "),
        ("lambda_m=1:2", "--grid lambda_m must be START:STOP:COUNT"),
        ("speed=1,2", "--grid must name one of curves, segments, activation"),
        ("lambda_m", "--grid must be NAME=START:STOP:COUNT or NAME=V1,V2,..."),
        ("chi_bm=0.1,0.1", "--grid chi_bm must not repeat values"),
    ],
)
def test_bad_grid_specs_exit_2_with_one_line(spec, message, capsys):
    assert main(["sweep", "--grid", spec]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err, err


def test_grid_forms_and_seeds():
    assert parse_grid("lambda-m=0.5:1.5:3")[1].tolist() == [0.5, 1.0, 1.5]
    assert parse_grid("N=5:20:4")[1].tolist() == [5, 10, 15, 20]
    assert parse_grid("curves=thelen2003,sfu")[1].tolist() == ["thelen2003", "sfu"]
    assert parse_seeds("3") == [0, 1, 2] and parse_seeds("4,9") == [4, 9]
    assert parse_seeds("5,") == [5]
    with pytest.raises(ValueError, match="--seeds must be a whole number"):
        parse_seeds("1.5,2")


@pytest.mark.parametrize(
    "argv,message",
    [
        (["--seeds", "0", "--nonlinear"], "--seeds count must be a whole number in [1, 10000]"),
        (["--out", "map.txt"], "--out must end in .nc (netCDF) or .csv"),
        (["--workers", "0", "--nonlinear"], "--workers must be a whole number in [1, 1024]"),
        (["--scheduler", "tcp://127.0.0.1:1"], "--scheduler applies to --nonlinear"),
        (["--grid", "chi_bm=0,1", "--grid", "chi_bm=0.5"], "--grid chi_bm is given twice"),
        (["--chi-bm", "2"], "--chi-bm must be a number in [0, 1]; got 2"),
        (["--nonlinear", "--grid", "segments=5,200000"], "segments must be a whole number in"),
        (["--lambda-m", "1.1"], "--lambda-m is swept by the default grid (lambda_m=0.5:1.7"),
        (["--grid", "lambda_m=1,1.1", "--lambda-m", "1.1"], "--lambda-m and --grid lambda_m"),
        (["--seed", "3", "--nonlinear"], "--seed has no effect on sweep; give the seeds with"),
        (["--method", "bdf"], "--method applies to --nonlinear ensembles"),
        (["--rtol", "1e-6"], "--rtol applies to --nonlinear ensembles"),
        (
            ["--nonlinear", "--model", "overdamped", "--method", "cvode"],
            "--method must be one of auto, rk45, bdf for the overdamped model",
        ),
    ],
)
def test_bad_sweep_options_exit_2(argv, message, capsys):
    assert main(["sweep", *argv]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err, err


def test_cli_linear_sweep_json(tmp_path, capsys):
    out = tmp_path / "m.nc"
    argv = ["sweep", "--grid", "lambda_m=0.85,1.15,1.45", "--grid", "chi_bm=0,0.0015"]
    assert main([*argv, "--json", "--out", str(out)]) == 0
    s = json.loads(capsys.readouterr().out)
    assert s["dims"] == {"chi_bm": 2, "lambda_m": 3} and s["points"] == 6
    # only lambda_M = 1.15 without base material is on the dip (paper, Figs. 3 and 6)
    assert s["unstable_points"] == 1 and s["stable_points"] == 5
    ds = load(out)
    assert not bool(ds["stable"].sel(lambda_m=1.15, chi_bm=0.0))
    assert bool(ds["stable"].sel(lambda_m=1.15, chi_bm=0.0015))


# ---------------------------------------------------------------------------------------
# ensembles: local, Dask, Ctrl-C
# ---------------------------------------------------------------------------------------
SMALL = {"segments": 5, "t_end": 4.0, "frames": 41}


def test_ensemble_reproduces_fig3_locally():
    ds = ensemble_map({"lambda_m": [0.85, 1.15, 1.45]}, 2, Chain(**SMALL))
    # six simulations: not worth starting processes, so the default runs them here
    assert ds.attrs["executor"] == "local:serial"
    assert ds.attrs["complete"] == 1 and ds.attrs["interrupted"] == 0
    assert bool(ds["done"].all()) and (ds["success"] == 1).all()
    split = ds["split"].values
    np.testing.assert_array_equal(split, [[0, 0], [1, 1], [0, 0]])
    np.testing.assert_array_equal(ds["nonlinear_stable"].values, [[1, 1], [0, 0], [1, 1]])
    assert np.isnan(ds["time_to_split"].sel(lambda_m=0.85)).all()
    # the split time is about ln(SPLIT_FACTOR) / growth rate of the linear theory
    g = float(ds["growth_rate"].sel(lambda_m=1.15))
    t = ds["time_to_split"].sel(lambda_m=1.15).values
    assert np.all((t > 0.8 * math.log(SPLIT_FACTOR) / g) & (t < 1.6 * math.log(SPLIT_FACTOR) / g))
    np.testing.assert_array_equal(ds["split_fraction"].values, [0, 1, 0])
    # seed s of a point is exactly simulate(Chain(seed=s)) at that point
    res = simulate(Chain(lambda_m=1.15, seed=1, **SMALL))
    assert float(ds["spread_final"].sel(lambda_m=1.15, seed=1)) == res.spread[-1]
    assert float(ds["time_to_split"].sel(lambda_m=1.15, seed=1)) == verdict(res).time_to_split


def test_serial_interrupt_returns_partial_results(monkeypatch):
    import muscle_core.sweep.ensemble as sw

    real = sw.run_point
    calls = []

    def flaky(*a, **k):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(*a, **k)

    monkeypatch.setattr(sw, "run_point", flaky)
    ds = sw.ensemble_map({"lambda_m": [0.85, 1.0, 1.15, 1.3]}, 2, Chain(**SMALL), workers=1)
    assert ds.attrs["interrupted"] == 1 and ds.attrs["complete"] == 0
    np.testing.assert_array_equal(ds["done"].values.all(axis=1), [True, True, False, False])
    for v in ENSEMBLE_VARIABLES:
        assert np.isnan(ds[v].values[2:]).all(), v
        if v != "time_to_split":  # NaN also means "never split"
            assert np.isfinite(ds[v].values[:2]).all(), v
    assert np.isnan(ds["split_fraction"].values[2:]).all()


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def dask_cluster(tmp_path_factory):
    """A real scheduler and two single-threaded worker processes on 127.0.0.1."""
    from distributed import Client

    here = tmp_path_factory.mktemp("dask")
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    log = open(here / "cluster.log", "w")  # closed at teardown
    procs = [
        subprocess.Popen(
            [str(BIN / "dask"), "scheduler", "--host", "127.0.0.1", "--port", str(port),
             "--no-dashboard"],
            cwd=here, env=env, stdout=log, stderr=subprocess.STDOUT,
        )
    ]  # fmt: skip
    try:
        for i in range(2):
            procs.append(
                subprocess.Popen(
                    [str(BIN / "dask"), "worker", address, "--nthreads", "1", "--no-nanny",
                     "--no-dashboard", "--host", "127.0.0.1", "--name", f"w{i}",
                     "--memory-limit", "0", "--death-timeout", "60"],
                    cwd=here, env=env, stdout=log, stderr=subprocess.STDOUT,
                )
            )  # fmt: skip
        with Client(address, timeout="60s") as client:
            client.wait_for_workers(2, timeout=90)
            assert len(client.scheduler_info()["workers"]) == 2
        yield address
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        log.close()


def test_ensemble_on_dask_cluster_matches_local(dask_cluster):
    axes = {"lambda_m": [0.85, 1.0, 1.15, 1.3, 1.45], "chi_bm": [0.0, 0.0015]}
    base = Chain(**SMALL)
    remote = ensemble_map(axes, 2, base, scheduler=dask_cluster)
    local = ensemble_map(axes, 2, base, workers=1)
    assert remote.attrs["executor"] == dask_cluster and remote.attrs["complete"] == 1
    assert bool(remote["done"].all())
    for v in ("success", "split", "nonlinear_stable", "time_to_split", "n_rhs"):
        np.testing.assert_array_equal(remote[v].values, local[v].values, err_msg=v)
    for v in ("spread_initial", "spread_final", "growth_rate_measured"):
        np.testing.assert_allclose(remote[v].values, local[v].values, rtol=1e-12, err_msg=v)
    # the physics: a linearly stable point never splits; one that grows fast enough to
    # pass SPLIT_FACTOR twice over within t_end always does
    g = remote["growth_rate"].broadcast_like(remote["split"])
    split = remote["split"].values
    assert not split[g.values < 0].any()
    fast = g.values * base.t_end > 2 * math.log(SPLIT_FACTOR)
    assert fast.any() and split[fast].all()


def test_cli_ensemble_on_dask_cluster(dask_cluster, tmp_path):
    out = tmp_path / "e.csv"
    cmd = [str(BIN / "muscle-core"), "sweep", "--nonlinear", "--grid", "lambda_m=0.85,1.15",
           "--seeds", "3", "--segments", "5", "--t-end", "4", "--frames", "41",
           "--scheduler", dask_cluster, "--out", str(out), "--json"]  # fmt: skip
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    s = json.loads(run.stdout)
    assert s["simulations"] == s["simulations_done"] == 6 and s["complete"]
    assert s["split_simulations"] == 3 and s["disagreements"] == 0
    assert s["executor"] == dask_cluster


@pytest.mark.parametrize(
    "where, sig",
    [
        ("local process pool", signal.SIGINT),
        ("dask cluster", signal.SIGINT),
        ("local process pool", signal.SIGTERM),  # docker stop, timeout, a batch time limit
    ],
)
def test_ctrl_c_stops_the_sweep_and_keeps_the_points_done(where, sig, tmp_path, request):
    """SIGINT or SIGTERM to a running ``muscle-core sweep`` stops it and saves the work."""
    if where == "dask cluster":
        address = request.getfixturevalue("dask_cluster")
        executor = ["--scheduler", address]
    else:
        executor = ["--workers", "2"]
    out = tmp_path / "partial.nc"
    cmd = [str(BIN / "muscle-core"), "sweep", "--nonlinear", "--grid", "lambda_m=0.8:1.5:400",
           "--seeds", "2", "--segments", "5", "--t-end", "4", "--frames", "41",
           *executor, "--out", str(out), "--json"]  # fmt: skip
    # A shell's background job inherits SIGINT ignored, and Python then keeps it so:
    # give the sweep the default disposition, as a terminal would.
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    seen = bytearray()

    def pump():
        while chunk := proc.stderr.read1(4096):
            seen.extend(chunk)

    reader = threading.Thread(target=pump, daemon=True)
    reader.start()
    deadline = time.monotonic() + 90
    done_so_far = 0
    while time.monotonic() < deadline and done_so_far < 20 and proc.poll() is None:
        counts = re.findall(rb"(\d+)/800 \[", bytes(seen))
        done_so_far = int(counts[-1]) if counts else 0
        time.sleep(0.05)
    assert proc.poll() is None, seen.decode(errors="replace")
    proc.send_signal(sig)
    stdout = proc.stdout.read()
    assert proc.wait(timeout=60) == 128 + sig
    reader.join(timeout=5)
    assert b"interrupted" in seen
    s = json.loads(stdout)
    assert s["interrupted"] and not s["complete"] and s["signal"] == sig.name
    assert sorted(p.name for p in tmp_path.iterdir()) == ["partial.nc"]  # no .part left
    assert 20 <= s["simulations_done"] < 800

    ds = load(out)
    assert ds.attrs["interrupted"] == 1 and ds.attrs["complete"] == 0
    done = ds["done"].values
    assert int(done.sum()) == s["simulations_done"]
    assert np.isfinite(ds["spread_final"].values[done]).all()
    assert np.isnan(ds["spread_final"].values[~done]).all()
    # the linear map is complete and the kept points are the right ones
    assert np.isfinite(ds["growth_rate"]).all()
    i, k = np.argwhere(done)[-1]
    lam = float(ds["lambda_m"][i])
    res = simulate(Chain(lambda_m=lam, seed=int(ds["seed"][k]), **SMALL))
    assert float(ds["spread_final"][i, k]) == res.spread[-1]
    if where == "dask cluster":  # the rest of the work was cancelled on the cluster
        from distributed import Client

        def ours(dask_scheduler):  # nested: cloudpickle ships it by value
            return sum(1 for key in dask_scheduler.tasks if str(key).startswith("muscle-sweep-"))

        with Client(address, timeout="30s") as client:
            for _ in range(100):
                left = client.run_on_scheduler(ours)
                if left == 0:
                    break
                time.sleep(0.1)
        assert left == 0


@pytest.mark.parametrize("engine", ["h5netcdf", "netcdf4"])
def test_netcdf_with_either_engine(engine, tmp_path, monkeypatch):
    """h5netcdf (needs h5py) is the engine; netCDF4 is the fallback without h5py."""
    import importlib.util

    import muscle_core.sweep.io as sw

    if engine == "h5netcdf" and importlib.util.find_spec("h5py") is None:
        pytest.skip("h5py is not installed: h5netcdf cannot write")
    if engine == "netcdf4" and importlib.util.find_spec("netCDF4") is None:
        pytest.skip("netCDF4 is not installed (the test extra installs it)")
    monkeypatch.setattr(sw, "netcdf_engine", lambda: engine)
    ds = ensemble_map({"lambda_m": [0.85, 1.15]}, 1, Chain(**SMALL), workers=1)
    back = load(save(ds, tmp_path / "e.nc"))
    for v in (*ENSEMBLE_VARIABLES, "done", "growth_rate", "stable", "split_fraction"):
        np.testing.assert_array_equal(back[v].values, ds[v].values, err_msg=v)
    assert back["done"].dtype == bool and back.attrs["complete"] == 1


# ---------------------------------------------------------------------------------------
# output files: checked before computing, never half-written, and read back with care
# ---------------------------------------------------------------------------------------
def _unwritable_dirs(tmp_path):
    dirs = [Path("/proc")]  # no file can be created there, whoever we are
    if os.geteuid() != 0:  # root writes anywhere else
        ro = tmp_path / "read-only"
        ro.mkdir()
        ro.chmod(0o500)
        dirs.append(ro)
    return dirs


def test_an_unwritable_out_is_refused_before_computing(tmp_path, monkeypatch, capsys):
    import muscle_core.sweep as sw

    def computed(*a, **k):
        raise AssertionError("the map was computed before --out was checked")

    monkeypatch.setattr(sw, "linear_map", computed)
    monkeypatch.setattr(sw, "ensemble_map", computed)
    for folder in _unwritable_dirs(tmp_path):
        for extra in ([], ["--nonlinear", "--grid", "lambda_m=1,1.1", "--seeds", "1"]):
            assert main(["sweep", *extra, "--out", str(folder / "map.nc")]) == 2
            err = capsys.readouterr().err
            assert err.count("\n") == 1 and "--out cannot be written" in err, err
    assert main(["sweep", "--out", str(tmp_path)]) == 2  # a folder is not a file
    assert "--out must end in .nc" in capsys.readouterr().err


@pytest.mark.parametrize("error", [OSError("disk full"), KeyboardInterrupt()])
@pytest.mark.parametrize("suffix", [".nc", ".csv"])
def test_a_failed_or_interrupted_write_leaves_no_file(error, suffix, tmp_path, monkeypatch):
    import pandas as pd
    import xarray as xr

    ds = linear_map({"lambda_m": [0.85, 1.15]})
    real_nc, real_csv = xr.Dataset.to_netcdf, pd.DataFrame.to_csv

    def half_then_fail(real):
        def write(self, target, *a, **k):
            if hasattr(target, "write"):
                target.write("a,b\n1,")  # some bytes are on disk
            else:
                Path(target).write_bytes(b"\x89HDF\r\n\x1a\n half")
            raise error

        return write

    monkeypatch.setattr(xr.Dataset, "to_netcdf", half_then_fail(real_nc))
    monkeypatch.setattr(pd.DataFrame, "to_csv", half_then_fail(real_csv))
    with pytest.raises(type(error)):
        save(ds, tmp_path / f"map{suffix}")
    assert list(tmp_path.iterdir()) == []


def test_load_says_what_the_file_is_and_what_is_wrong(tmp_path):
    import h5py
    import xarray as xr

    from muscle_core.sweep import MapFileError

    good = save(linear_map({"lambda_m": np.linspace(0.5, 1.7, 50), "chi_bm": [0, 1e-3]}),
                tmp_path / "map.nc")  # fmt: skip
    data = good.read_bytes()
    # truncated
    (tmp_path / "cut.nc").write_bytes(data[: len(data) // 2])
    # one bit flipped inside the growth rates (caught by the Fletcher-32 checksum)
    with h5py.File(good) as f:
        info = f["growth_rate"].id.get_chunk_info(0)
    flipped = bytearray(data)
    flipped[info.byte_offset + info.size // 2] ^= 0x04
    (tmp_path / "flip.nc").write_bytes(bytes(flipped))
    # a netCDF file of someone else's
    xr.Dataset({"temperature": ("x", np.arange(3.0))}).to_netcdf(tmp_path / "other.nc")
    (tmp_path / "notes.nc").write_text("not a map\n")
    (tmp_path / "empty.nc").write_bytes(b"")
    save(linear_map({"lambda_m": [1.0, 1.1]}), tmp_path / "map.csv")
    cases = {
        "cut.nc": f"netCDF-4/HDF5 file of {len(data) // 2} bytes but cannot be read: it is",
        "flip.nc": "a checksum does not match",
        "other.nc": "but not a muscle-core stability map (no muscle_core_version attribute",
        "notes.nc": "is a text file of 10 bytes, not a netCDF map",
        "empty.nc": "is an empty file",
        "map.csv": "is a CSV map of",
    }  # fmt: skip
    for name, message in cases.items():
        with pytest.raises(MapFileError) as err:
            load(tmp_path / name)
        assert str(tmp_path / name) in str(err.value) and message in str(err.value), err.value
    with pytest.raises(FileNotFoundError, match="no such file"):
        load(tmp_path / "missing.nc")
    assert float(load(good)["growth_rate"].max()) > 0  # the good file still loads
