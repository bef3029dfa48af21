"""The exchange protocol over DDS, with a cheap stand-in for the lubrication solve (test only).

The real CoupledStepper runs in the dynamics node; the lubrication nodes use
test/ros_helpers/fake_cosim.SideSolver (spring-damper films), so these tests exercise the
plumbing independently of the Reynolds kernel: one converged state per step, reactions matched
by (step, iteration), field images per side and step, equality with the same loop in-process,
resend of a lost exchange, a clear error naming the side when it never answers or dies.
"""
import json
import os
import signal
import subprocess
import sys
import time

import pytest

from _rostest import (HELPERS, PY, fake_env, node_cmd, ros_env, start, stop_all,  # noqa: F401
                      write_params)
from pistontribo_ros import layouts
from pistontribo_ros.tools import bagio

pytestmark = pytest.mark.ros
WINDOW = {"start_deg": -10.0, "end_deg": 10.0, "step_deg": 1.0, "warmup": False}


def _records(bag, topic):
    return [dict(zip(m.layout.dim[0].label.split(","), m.data.tolist()))
            for t, _ty, _ts, m in bagio.iter_messages(bag, topics=[topic])]


def test_cli_run_bag_has_one_state_two_reactions_fields_per_step_equal_to_in_process(ros_env, tmp_path):
    env = fake_env(ros_env)
    out = tmp_path / "run"
    r = subprocess.run([PY, "-m", "pistontribo_ros.cli", "run", "--output", str(out), "--mesh", "40x8",  # noqa
                        "--start-deg", "-10", "--end-deg", "10", "--no-warmup", "--quiet",
                        "--domain-id", env["ROS_DOMAIN_ID"], "--cosim-module", "fake_cosim"],
                       env=env, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    assert f"bag: {out / 'bag'}" in r.stdout and "run completed: 20 steps" in r.stdout
    bag = out / "bag"
    info = bagio.bag_info(bag)
    assert info["complete"] and info["first_topic"] == layouts.RUN_INFO
    run_info = json.loads(info["custom_data"]["pistontribo.run_info"])
    assert run_info["solver"]["mesh_nx"] == 40 and "radial_clearance_m" in run_info["params_file_text"]
    states = _records(bag, layouts.STATE)
    assert [int(s["step"]) for s in states] == list(range(21))  # exactly one per step, none missing
    trials = _records(bag, layouts.TRIAL_STATE)
    for side in ("major", "minor"):
        reac = _records(bag, layouts.side_topic(side, "reaction"))
        keys = [(int(x["step"]), int(x["iteration"])) for x in reac]
        assert len(keys) == len(set(keys))  # no duplicate answer in a clean run
        assert set(keys) == {(0, 0)} | {(int(t["step"]), int(t["iteration"])) for t in trials}
        for leaf in layouts.FIELD_LEAVES:
            imgs = [m for _t, _ty, _ts, m in bagio.iter_messages(bag, topics=[layouts.side_topic(side, leaf)])]
            assert len(imgs) == 21 and all(m.header.frame_id == side for m in imgs)
            assert [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in imgs] == \
                [layouts.sim_time_ns(s["time_s"]) for s in states]
    # the same loop in-process gives the same numbers (bit-identical: float64 over the wire)
    sys.path.insert(0, HELPERS)
    import fake_cosim
    from pistontribo_ros.core.config import load_config
    ref = fake_cosim.run_in_process(load_config(out / "params.yaml"))
    assert len(ref) == len(states)
    for a, b in zip(ref, states):
        for k in ("e_t_m", "e_b_m", "reaction_force_N", "reaction_moment_Nm", "gas_force_N", "iteration"):
            assert a[k] == b[k], (k, a["step"], a[k], b[k])


def _suite(env, tmp_path, dyn_extra=None, lub_extra=None, sides=("major", "minor")):
    params = write_params(tmp_path / "p.yaml", solver={"mesh_nx": 40, "mesh_ny": 8}, simulation=WINDOW)
    procs = {}
    for s in sides:
        procs[s] = start(node_cmd("lubrication_node", params, side=s, cosim_module="fake_cosim",
                                  **(lub_extra or {})), env, tmp_path / f"{s}.log")
    procs["dyn"] = start(node_cmd("dynamics_node", params, cosim_module="fake_cosim", first_timeout_s=20.0,
                                  **(dyn_extra or {})), env, tmp_path / "dyn.log")
    return procs


def test_lost_exchange_is_resent_and_duplicates_are_ignored(ros_env, tmp_path):
    env = fake_env(ros_env, FAKE_STALL="minor:5:2.5")
    procs = _suite(env, tmp_path, dyn_extra={"exchange_timeout_s": 1.0, "max_retries": 5})
    try:
        assert procs["dyn"].wait(timeout=60) == 0
    finally:
        stop_all(procs.values())
    log = (tmp_path / "dyn.log").read_text()
    assert "no reaction from minor for step 5 iteration 0" in log and "resending" in log
    assert "duplicate reaction from major (5, 0) ignored" in log  # major answered the resend again
    assert "stale reaction from minor (step 5, iteration 0) ignored" in log  # late answers to resends
    assert "duplicate trial (step 5, iteration 0): answering it again" in (tmp_path / "minor.log").read_text()


def test_side_that_never_answers_stops_the_run_naming_it(ros_env, tmp_path):
    env = fake_env(ros_env, FAKE_STALL="major:3:60")
    procs = _suite(env, tmp_path, dyn_extra={"exchange_timeout_s": 1.0, "max_retries": 2})
    t0 = time.time()
    try:
        assert procs["dyn"].wait(timeout=60) == 1
    finally:
        stop_all(procs.values())
    assert time.time() - t0 < 30
    log = (tmp_path / "dyn.log").read_text()
    assert "no reaction from the major side for step 3 iteration 0 after 2 resends" in log, log[-2000:]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_stops_a_lubrication_node_in_the_middle_of_a_solve(ros_env, tmp_path, sig):
    # rclpy's handler only shuts the context down; the solve polls it (a paper-mesh solve takes
    # minutes: before, the node ignored SIGINT and SIGTERM until its solve ended)
    env = fake_env(ros_env, FAKE_STALL="major:3:120")
    procs = _suite(env, tmp_path)
    log = tmp_path / "major.log"
    try:
        t0 = time.time()
        while time.time() - t0 < 60 and "fake stall" not in (log.read_text() if log.exists() else ""):
            time.sleep(0.1)
        assert "fake stall: major side, step 3" in log.read_text()
        procs["major"].send_signal(sig)
        t1 = time.time()
        assert procs["major"].wait(timeout=20) == 0
        assert time.time() - t1 < 5.0
    finally:
        stop_all(procs.values())
    text = log.read_text()
    if sig == signal.SIGTERM:  # (SIGINT may instead raise KeyboardInterrupt in the solve: same exit)
        assert "shutdown requested: solve of step 3 iteration 0 stopped" in text
    assert "Failed to publish log message to rosout" not in text, text[-2000:]


def test_missing_side_at_startup_is_named(ros_env, tmp_path):
    procs = _suite(fake_env(ros_env), tmp_path, dyn_extra={"startup_timeout_s": 3.0}, sides=("major",))
    try:
        assert procs["dyn"].wait(timeout=60) == 1
    finally:
        stop_all(procs.values())
    assert "lubrication node of side minor" in (tmp_path / "dyn.log").read_text()


def test_dynamics_detects_a_killed_lubrication_node(ros_env, tmp_path):
    env = fake_env(ros_env, FAKE_SOLVE_S="0.2", FAKE_MARK_DIR=str(tmp_path))
    params = write_params(tmp_path / "p.yaml", solver={"mesh_nx": 40, "mesh_ny": 8},
                          simulation=dict(WINDOW, end_deg=300.0))
    procs = {s: start(node_cmd("lubrication_node", params, side=s, cosim_module="fake_cosim"), env,
                      tmp_path / f"{s}.log") for s in ("major", "minor")}
    procs["dyn"] = start(node_cmd("dynamics_node", params, cosim_module="fake_cosim", exchange_timeout_s=120.0),
                         env, tmp_path / "dyn.log")
    try:
        # kill the minor side once the stepping is under way (its first trial solves done): a
        # fixed 6 s sleep was outlasted by the start-up on a loaded machine, and a node killed
        # before the dynamics had discovered it is a start-up failure (startup_timeout_s), not this
        mark, t_wait = tmp_path / "minor.solved", time.time()
        while time.time() - t_wait < 90 and procs["dyn"].poll() is None:
            if mark.exists() and mark.read_text().split()[:1] not in ([], ["0"]):
                break
            time.sleep(0.2)
        assert procs["dyn"].poll() is None
        assert mark.exists(), "the minor side never solved a step"
        procs["minor"].send_signal(signal.SIGKILL)
        t0 = time.time()
        assert procs["dyn"].wait(timeout=40) == 1
        assert time.time() - t0 < 30  # via the graph (short participant lease), not the 120 s timeout
    finally:
        stop_all(procs.values())
    assert "lubrication node of side minor is gone" in (tmp_path / "dyn.log").read_text()


def _start_long_fake_run(env, out, **popen_kw):
    """`pistontribo run` of a long window with the fake solver (0.1 s per solve), returned once
    its bag holds recorded steps."""
    p = subprocess.Popen([PY, "-m", "pistontribo_ros.cli", "run", "--output", str(out), "--mesh", "40x8",
                          "--start-deg", "-60", "--end-deg", "300", "--no-warmup", "--quiet",
                          "--domain-id", env["ROS_DOMAIN_ID"], "--cosim-module", "fake_cosim"],
                         env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **popen_kw)
    mcap = out / "bag" / "bag.mcap"
    t0 = time.time()
    while time.time() - t0 < 60:  # wait until steps are being recorded
        time.sleep(0.5)
        if mcap.exists() and mcap.stat().st_size > 20000:
            break
    return p


def test_cli_killing_a_lubrication_node_ends_the_run_with_a_clear_error_and_a_readable_bag(ros_env, tmp_path):
    env = fake_env(ros_env, FAKE_SOLVE_S="0.1")
    out = tmp_path / "run"
    p = _start_long_fake_run(env, out)
    bag = out / "bag"
    try:
        time.sleep(2.0)
        assert p.poll() is None
        pid = json.loads((out / "logs" / "pids.json").read_text())["lubrication_major"]
        os.kill(pid, signal.SIGKILL)
        stdout, stderr = p.communicate(timeout=90)
    finally:
        if p.poll() is None:
            p.terminate()  # the CLI stops its nodes on SIGTERM
            p.communicate(timeout=60)
    assert p.returncode == 1, stdout + stderr
    assert "run FAILED" in stderr and "side major" in stderr and "last converged step" in stderr, stderr
    info = bagio.bag_info(bag)
    assert info["complete"]  # the recorder still closed the bag
    steps = [int(m.data[0]) for _t, _ty, _ts, m in bagio.iter_messages(bag, topics=[layouts.STATE])]
    assert steps and steps == list(range(len(steps)))


def test_cli_ends_the_run_itself_when_the_dynamics_node_does_not_report_a_dead_solver(ros_env, tmp_path):
    # the dynamics node finds a killed lubrication node through the DDS graph; if it does not
    # end the run (here: it is stopped), the CLI does, DEAD_NODE_DEFER_S after the death (a
    # full make test once waited past 90 s for a dynamics node that never reported)
    from pistontribo_ros.cli import DEAD_NODE_DEFER_S
    env = fake_env(ros_env, FAKE_SOLVE_S="0.1")
    out = tmp_path / "run"
    p = _start_long_fake_run(env, out)
    pids = {}
    try:
        time.sleep(2.0)
        assert p.poll() is None
        pids = json.loads((out / "logs" / "pids.json").read_text())
        os.kill(pids["dynamics"], signal.SIGSTOP)
        os.kill(pids["lubrication_major"], signal.SIGKILL)
        t0 = time.time()
        stdout, stderr = p.communicate(timeout=DEAD_NODE_DEFER_S + 60)
        took = time.time() - t0
    finally:
        if p.poll() is None:
            p.terminate()
            p.communicate(timeout=60)
        if "dynamics" in pids and _alive(pids["dynamics"]):
            os.kill(pids["dynamics"], signal.SIGKILL)
    assert p.returncode == 1, stdout + stderr
    assert "lubrication node of side major exited with code -9 during the run" in stderr, stderr
    assert DEAD_NODE_DEFER_S <= took, took
    assert not any(_alive(pid) for name, pid in pids.items() if name != "cli")
    assert bagio.bag_info(out / "bag")["complete"]


def _alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie (exited, not yet reaped by its parent) counts as gone
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split(")")[-1].split()[0] != "Z"
    except OSError:
        return False


@pytest.mark.parametrize("signals", [(signal.SIGTERM, signal.SIGTERM), (signal.SIGINT, signal.SIGINT)])
def test_cli_a_second_signal_during_shutdown_still_stops_every_node(ros_env, tmp_path, signals):
    # a second SIGTERM (a process manager's retry) or Ctrl-C (an impatient user) used to raise
    # KeyboardInterrupt inside the CLI's clean-up: it left the lubrication nodes and the
    # recorder running with the bag open
    env = fake_env(ros_env, FAKE_SOLVE_S="0.1")
    out = tmp_path / "run"
    # its own session: the signals reach the CLI only, as from a process manager
    p = _start_long_fake_run(env, out, start_new_session=True)
    bag = out / "bag"
    pids = {}
    try:
        assert p.poll() is None
        pids = json.loads((out / "logs" / "pids.json").read_text())
        p.send_signal(signals[0])
        time.sleep(0.3)  # the CLI is stopping the nodes
        p.send_signal(signals[1])
        stdout, stderr = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate(timeout=30)
        for pid in pids.values():
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
    assert p.returncode == 1, stdout + stderr
    assert "interrupted" in stderr, stderr
    t0 = time.time()
    while time.time() - t0 < 10 and any(_alive(pid) for pid in pids.values()):
        time.sleep(0.2)
    left = [name for name, pid in pids.items() if _alive(pid)]
    assert not left, f"nodes still running after the CLI exited: {left}"
    assert bagio.bag_info(bag)["complete"]
