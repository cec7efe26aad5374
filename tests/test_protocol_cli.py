"""``muscle-core simulate --protocol``, ``campbell2011`` and ``heidlauf2017``."""

from __future__ import annotations

import json

import pytest

from muscle_core.cli import main


def _json(capsys, argv):
    rc = main([*argv, "--json"])
    out, err = capsys.readouterr()
    return rc, (json.loads(out) if out.strip() else None), err


def test_simulate_a_protocol_file_reports_every_measure(capsys, tmp_path):
    p = tmp_path / "p.json"
    p.write_text(
        json.dumps(
            {
                "stretch": {"t": [0, 0.3, 0.7, 1.5], "lambda_m": [1.0, 1.0, 1.2, 1.2]},
                "activation": 1.0,
            }
        )
    )
    rc, out, err = _json(
        capsys,
        [
            "simulate",
            "--protocol",
            str(p),
            "--segments",
            "20",
            "--strength-cov",
            "0.05",
            "--frames",
            "61",
        ],
    )
    assert rc == 0, err
    assert len(out["time"]) == len(out["muscle_force"]) == len(out["cov_percent"]) == 61
    assert len(out["stretch"][0]) == 20
    assert out["lambda_m"][0] == 1.0 and out["lambda_m"][-1] == pytest.approx(1.2)
    rfe = out["residual_force_enhancement"]
    assert rfe["lambda_final"] == pytest.approx(1.2) and rfe["reference_success"]
    assert rfe["enhancement"] == pytest.approx(rfe["force_after_stretch"] - rfe["force_isometric"])
    assert set(out["split"]) == {"split", "time_to_split", "largest_gap", "size", "long_segments"}
    assert out["heterogeneity"]["strength_cov"] > 0.03
    assert out["solver"]["success"]


def test_simulate_a_builtin_with_titin(capsys):
    rc, out, err = _json(
        capsys, ["simulate", "--protocol", "heidlauf2017", "--segments", "20", "--titin", "2.5"]
    )
    assert rc == 0, err
    assert out["protocol"]["name"] == "heidlauf2017"
    assert out["titin_stiffness"] == 2.5
    assert out["titin_unloaded_min"] is not None


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--protocol", "zigzag"], "--protocol must be a .json or .csv file or one of"),
        (
            ["--protocol", "isometric", "--lambda-m", "1.1"],
            "--lambda-m has no effect with --protocol",
        ),
        (
            ["--protocol", "isometric", "--strength-cov", "0.9"],
            r"--strength-cov must be a number in \[0, 0.3\]",
        ),
        (["--titin", "x"], r"--titin must be a number in \[0, 100\]"),
        (["--protocol", "isometric", "--model", "overdamped"], "not available with protocols"),
        (
            ["--heterogeneity-seed", "1.5", "--strength-cov", "0.1"],
            "--heterogeneity-seed must be a whole number",
        ),
    ],
)
def test_bad_protocol_options_exit_2_with_one_line(capsys, argv, message):
    rc = main(["simulate", *argv])
    out, err = capsys.readouterr()
    assert rc == 2 and out == ""
    assert err.count("\n") == 1
    assert __import__("re").search(message, err), err


def test_campbell2011_force_enhancement_needs_heterogeneity(tmp_path, capsys):
    rc, out, err = _json(capsys, ["campbell2011", "--out", str(tmp_path)])
    assert rc == 0, err
    for name in (
        "campbell_force.png",
        "campbell_stretches.png",
        "campbell_rfe.png",
        "summary.json",
    ):
        assert (tmp_path / name).stat().st_size > 1000
    runs = out["runs"]
    assert abs(runs["uniform"]["residual_force_enhancement"]["enhancement_percent"]) < 1e-6
    for label in ("strength ±10 % (alpha = 0.2)", "strength SD 2.1 %"):
        assert runs[label]["residual_force_enhancement"]["enhancement_percent"] > 2.0
    sizes = [r["enhancement_percent"] for r in out["enhancement_by_stretch"]]
    assert sizes[-1] > sizes[0]  # grows with the stretch, as Campbell's Fig. 3
    assert json.loads((tmp_path / "summary.json").read_text())["segments"] == 50


def test_heidlauf2017_cov_grows_without_titin_and_stays_bounded_with_it(tmp_path, capsys):
    rc, out, err = _json(capsys, ["heidlauf2017", "--out", str(tmp_path)])
    assert rc == 0, err
    for name in (
        "heidlauf_cov.png",
        "heidlauf_force.png",
        "heidlauf_stretches.png",
        "titin_map.png",
    ):
        assert (tmp_path / name).stat().st_size > 1000
    runs, k = out["runs"], out["titin_stiffness_used"]
    for var in ("active (strength CoV 5 %)", "length (optimal-length CoV 1 %)"):
        without = runs[f"{var}, without titin"]["cov_percent_at"]
        with_t = runs[f"{var}, titin k_T = {k:g}"]["cov_percent_at"]
        assert without["end of hold"] > 5.0
        assert with_t["end of hold"] < 0.3 * without["end of hold"]
        assert runs[f"{var}, without titin"]["split"]["split"]
        assert not runs[f"{var}, titin k_T = {k:g}"]["split"]["split"]
    tc = out["titin_vs_chi_at_1.15"]
    assert 0 < tc["chi_bm_critical"] < tc["chi_bm_critical_whole_dip"]
    assert tc["titin_stiffness_critical"] > 0


def test_literature_commands_refuse_model_options(capsys, tmp_path):
    assert main(["heidlauf2017", "--out", str(tmp_path), "--segments", "10"]) == 2
    assert "has no effect" in capsys.readouterr().err


def test_simulate_checks_the_options_of_an_experiment():
    from muscle_core import simulate
    from muscle_core.experiment import Experiment
    from muscle_core.protocols import builtin

    exp = Experiment(builtin("stretch-hold"), segments=10)
    with pytest.raises(ValueError, match="method must be one of cvode"):
        simulate(exp, method="rk45")
    with pytest.raises(ValueError, match="rtol must be a number in"):
        simulate(exp, rtol=2.0)
    res = simulate(exp, max_steps=20)
    assert not res.success and int(res.status) == 1  # the budget is the whole run's
    assert res.t[-1] < exp.protocol.t_end


def test_an_unperturbed_protocol_run_is_uniform_until_the_stretch_moves_it(capsys):
    # --perturbation 0 is allowed with --protocol (a chain's range is (0, 0.1]). The
    # uniform chain is an equilibrium while held (t < t_stretch = 0.5 s): it stays exactly
    # uniform; the moving end then accelerates the masses unevenly (no random start is
    # needed for the dip to split it). The mean stretch is lambda_M(t) throughout.
    rc, out, _ = _json(
        capsys, ["simulate", "--protocol", "stretch-hold", "--perturbation", "0", "--segments", "8"]
    )
    assert rc == 0 and out["solver"]["success"]
    for t, row, lam in zip(out["time"], out["stretch"], out["lambda_m"], strict=True):
        assert abs(sum(row) / len(row) - lam) < 1e-9
        if t < 0.5:
            assert max(row) - min(row) < 1e-12
    assert max(max(r) - min(r) for r in out["stretch"]) > 0.01
    rc, _, err = _json(capsys, ["simulate", "--perturbation", "0"])
    assert rc == 2 and "--perturbation must be a number in (0, 0.1]" in err


def test_start_rest_or_uniform_sets_the_first_frame(capsys):
    # at lambda_M = 1.15 every passive curve is taut, so at rest each segment is at one
    # l~ = l_i / r_i: the lengths vary exactly as the optimal lengths do
    argv = ["simulate", "--protocol", "isometric", "--segments", "8", "--length-cov", "0.2"]
    argv += ["--perturbation", "0"]
    rc, rest, err = _json(capsys, argv)
    assert rc == 0, err
    assert rest["start"] == "rest"
    het = rest["heterogeneity"]
    assert rest["cov_initial_percent"] == pytest.approx(100 * het["optimal_length_cov"], rel=1e-9)
    rc, uniform, err = _json(capsys, [*argv, "--start", "uniform"])
    assert rc == 0, err
    assert uniform["start"] == "uniform" and uniform["cov_initial_percent"] < 1e-9
    with pytest.raises(SystemExit) as exc:
        main([*argv, "--start", "relaxed"])
    assert exc.value.code == 2
    assert "--start: invalid choice: 'relaxed' (choose from 'rest', 'uniform')" in (
        capsys.readouterr().err
    )
