"""pistontribo run: bad arguments or a bad config give a clear error (exit 2) before any node starts."""
import os
import subprocess
import sys

import pytest

from pistontribo_ros import cli

pytestmark = pytest.mark.ros
CFG = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "config", "f1_v10.yaml")


def _run(capsys, tmp_path, *argv):
    out = tmp_path / "out"
    rc = cli.main(["run", "--output", str(out), *argv])
    err = capsys.readouterr().err
    return rc, err, out


@pytest.mark.parametrize("argv, needle", [
    (["--mesh", "40by8"], "--mesh (solver.mesh_nx/solver.mesh_ny): expected NXxNY"),
    (["--mesh", "3x8"], "--mesh (solver.mesh_nx)"),
    (["--start-deg", "100", "--end-deg", "0"], "--end-deg (simulation.end_deg): must be greater"),
    (["--step-deg", "-1"], "--step-deg (simulation.step_deg): must be positive"),
    (["--start-deg", "0", "--end-deg", "10", "--step-deg", "3"], "does not divide the window"),
    (["--config", "/nonexistent/x.yaml"], "--config: file not found"),
    (["--gas", "/nonexistent/bench.csv"], "--gas (gas.source): file not found"),
    (["--domain-id", "999"], "--domain-id: must be in 0..232"),
])
def test_bad_arguments_exit_2_naming_the_argument(capsys, tmp_path, argv, needle):
    rc, err, out = _run(capsys, tmp_path, *argv)
    assert rc == 2
    assert needle in err, err
    assert not (out / "bag").exists() and not (out / "logs").exists()  # no node was started


def test_bad_config_names_the_key(capsys, tmp_path):
    text = open(CFG, encoding="utf-8").read().replace("radial_clearance_m: 5.75e-5", "radial_clearance_m: -5.75e-5")
    bad = tmp_path / "bad.yaml"
    bad.write_text(text)
    rc, err, out = _run(capsys, tmp_path, "--config", str(bad))
    assert rc == 2 and "piston.radial_clearance_m" in err and "positive" in err, err
    assert not (out / "bag").exists()
    bad.write_text(text.replace("radial_clearance_m: -5.75e-5", "radial_clearance_m: 5.75e-5") + "    bogus_key: 1\n")
    rc, err, _ = _run(capsys, tmp_path, "--config", str(bad))
    assert rc == 2 and "bogus_key" in err and "unknown" in err, err


def test_malformed_bench_file_is_rejected(capsys, tmp_path):
    f = tmp_path / "bench.csv"
    f.write_text("# synthetic\ncrank_angle_deg,pressure_psi\n0,1\n")
    rc, err, _ = _run(capsys, tmp_path, "--gas", str(f))
    assert rc == 2 and "--gas" in err and "header" in err, err


def test_output_holding_a_bag_is_refused(capsys, tmp_path):
    (tmp_path / "out" / "bag").mkdir(parents=True)
    rc, err, _ = _run(capsys, tmp_path)
    assert rc == 2 and "already holds a bag" in err


def test_console_script_exit_code_and_message():
    r = subprocess.run([sys.executable, "-m", "pistontribo_ros.cli", "run", "--mesh", "x"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "pistontribo run: error: --mesh" in r.stderr


def test_effective_params_file_roundtrips(tmp_path):
    from pistontribo_ros.core.config import load_config

    args = cli._parser().parse_args(["run", "--output", str(tmp_path / "o"), "--mesh", "60x10",
                                     "--start-deg", "-20", "--end-deg", "20", "--no-warmup"])
    plan = cli.prepare(args, ["run"])
    cfg = load_config(plan["params"])
    assert cfg == plan["cfg"]
    assert (cfg.solver.mesh_nx, cfg.solver.mesh_ny, cfg.simulation.warmup) == (60, 10, False)
    assert plan["nsteps"] == 40


@pytest.mark.parametrize("step, needle", [(None, "no step converged yet"), (4, "last converged step 4")])
def test_failed_run_summary_says_how_far_it_got(capsys, tmp_path, step, needle):
    # stopped while the initial state was still being solved (a paper-mesh step 0 takes minutes):
    # no state message arrived, so no step may be called converged
    plan = {"bag": str(tmp_path / "bag"), "out": str(tmp_path)}
    prog = {"step": step, "angle": None, "films": cli._StepFilms(), "t0": None, "warmup": None, "status": None}
    cli._summary(plan, prog, 1, "interrupted", {})
    err = capsys.readouterr().err
    assert "run FAILED: interrupted" in err and needle in err, err


def test_window_minimum_film_is_that_of_the_converged_exchanges():
    # A 1800x180 run printed 0.102 um, the film of a trial state of step 4 that the dynamics
    # corrected in its next exchanges, while every converged film stayed above 0.175 um.  The
    # CLI now counts each side's last exchange of each step, as `pistontribo inspect` does.
    from pistontribo_ros.tools.inspect import converged_by_step
    records = [  # (side, step, exchange iteration, min film m), in arrival order
        ("major", 3, 0, 0.181e-6), ("minor", 3, 0, 0.183e-6),
        ("major", 3, 1, 0.178e-6), ("minor", 3, 1, 0.177e-6),
        ("major", 4, 0, 0.180e-6), ("minor", 4, 0, 0.114e-6),
        ("major", 4, 1, 0.179e-6), ("minor", 4, 1, 0.102e-6),
        ("major", 4, 2, 0.179e-6), ("minor", 4, 2, 0.176e-6),
        ("minor", 5, 0, float("nan")),  # a reaction without a film (none computed) is skipped
    ]
    films = cli._StepFilms()
    assert films.min_film_m() == float("inf")
    for side, step, it, h in records:
        films.add(side, step, it, h)
    assert films.min_film_m() == pytest.approx(0.176e-6, abs=0.0)
    expected = min(r["min_film_m"] for side in ("major", "minor")
                   for r in converged_by_step([{"step": s, "iteration": i, "min_film_m": h}
                                               for sd, s, i, h in records[:-1] if sd == side]))
    assert films.min_film_m() == expected
    assert films.min_film_m(upto_step=3) == pytest.approx(0.177e-6, abs=0.0)  # steps 0..3 only
    # a late, older exchange of a step does not replace its newer one
    films.add("minor", 4, 1, 0.05e-6)
    assert films.min_film_m() == pytest.approx(0.176e-6, abs=0.0)


def test_a_failed_step_is_not_reported_as_converged(capsys, tmp_path):
    # The dynamics node publishes the last state of a step that failed (eq. 22) with
    # converged = 0 before it stops; the summary said "last converged step 1" for a run whose
    # step 1 failed (120x12 from 0 deg).
    prog = {"step": None, "angle": None, "films": cli._StepFilms(), "t0": None, "warmup": None, "status": None}
    cli._take_state(prog, {"step": 0.0, "crank_angle_rad": 0.0, "converged": 1.0})
    cli._take_state(prog, {"step": 1.0, "crank_angle_rad": 0.01745, "converged": 0.0})
    assert prog["step"] == 0
    prog["films"].add("major", 0, 0, 2.0e-6)
    prog["films"].add("major", 1, 49, 0.0)  # a trial of the failed step
    cli._summary({"bag": str(tmp_path / "bag"), "out": str(tmp_path)}, prog, 1,
                 "step 1 did not converge (eq. 22) in 50 iterations", {})
    out, err = capsys.readouterr()
    assert "last converged step 0" in err
    assert "minimum film over the window: 2.000 um" in out


def test_the_summary_names_the_side_solves_that_did_not_converge(capsys, tmp_path):
    # A non-converged trial solve (iteration cap) still feeds the dynamics' next iterate; the
    # paper-mesh run with the steady start had two on the minor side that nothing reported.
    prog = {"step": None, "angle": None, "films": cli._StepFilms(), "t0": None, "warmup": None, "status": None}
    cli._take_state(prog, {"step": 0.0, "crank_angle_rad": 0.0, "converged": 1.0})
    for side, step, it, ok in [("major", 0, 0, True), ("minor", 0, 0, True), ("major", 1, 0, True),
                               ("minor", 1, 0, False), ("minor", 1, 0, False),  # a resend counts once
                               ("major", 1, 1, True), ("minor", 1, 1, True)]:
        prog["films"].add(side, step, it, 1e-6, ok)
    cli._take_state(prog, {"step": 1.0, "crank_angle_rad": 0.01745, "converged": 1.0})
    cli._summary({"bag": str(tmp_path / "bag"), "out": str(tmp_path)}, prog, 0, None, {})
    out = capsys.readouterr().out
    assert ("side solves: major 3, minor 3 (1 not converged: step 1 exchange 0); the dynamics iterated on "
            "with those reactions") in out, out
    films = cli._StepFilms()
    films.add("major", 0, 0, 1e-6)
    assert films.solves_line() == "side solves: major 1, every one converged"
    assert cli._StepFilms().solves_line() is None


def test_the_progress_line_says_what_runs_before_step_0(capsys):
    # at the paper mesh the lead-in and step 0 take ~2 min after the warm-up: the line said
    # "warm-up/start" through all of it
    prog = {"step": None, "angle": None, "films": cli._StepFilms(), "t0": None, "warmup": None, "status": None}
    seen = []
    for w in (None, {"cycles": 2, "lead_in": [{"crank_angle_rad": -1.0}]}, {"disabled": True}):
        prog["warmup"] = w
        cli._progress(prog, 10, tty=False)
        seen.append(capsys.readouterr().out)
    assert "warm-up/start" in seen[0] and "lead-in/step 0" in seen[1] and " step 0 " in seen[2], seen
    assert len({len(x) for x in seen}) == 1  # the same width
