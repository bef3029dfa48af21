"""Shared fixtures of the node tests: isolated ROS domain per test, localhost only."""
import fcntl
import os
import random
import sys
import tempfile

import pytest

from pistontribo_ros.nodes._env import node_env

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
HELPERS = os.path.join(ROOT, "test", "ros_helpers")
PY = sys.executable
_USED_DOMAINS = {}  # domain id -> its lock file, held open until this test process exits


def _fresh_domain():
    """A ROS domain id in 100-200 that no earlier test of this process and no other test process
    on this machine holds: each id is taken with an exclusive lock on a file in the temporary
    directory, released by the kernel when the process ends.  (Two test suites run at once, as a
    fresh-clone check beside the working copy's, drew the same random ids: a test's dynamics node
    then saw the other suite's nodes, and a node test failed in each.)"""
    rng = random.Random(os.getpid() ^ int.from_bytes(os.urandom(4), "little"))
    for d in rng.sample(range(100, 201), 101):
        if d in _USED_DOMAINS:
            continue
        fh = open(os.path.join(tempfile.gettempdir(), f"pistontribo_test_domain_{d}.lock"), "a")
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            continue
        _USED_DOMAINS[d] = fh
        return d
    raise RuntimeError("no free ROS domain id in 100-200 (101 tests or other test processes hold them)")


@pytest.fixture
def ros_env():
    """Child-process environment: distinct ROS_DOMAIN_ID in 100-200, localhost discovery, SHM profile."""
    env = node_env(domain_id=_fresh_domain())
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONPATH"] = ROOT + os.pathsep + env.get("PYTHONPATH", "")
    return env


def write_params(path, **sections):
    """Params file with the given overrides ({section: {key: value}}) on top of the core defaults."""
    import yaml

    doc = {"/**": {"ros__parameters": {"use_sim_time": True, **sections}}}
    with open(path, "w", encoding="utf-8") as fh:
        yaml.safe_dump(doc, fh)
    return str(path)


def node_cmd(module, params, **p):
    cmd = [PY, "-m", f"pistontribo_ros.nodes.{module}", "--ros-args", "--params-file", str(params)]
    for k, v in p.items():
        v = ("true" if v else "false") if isinstance(v, bool) else v
        cmd += ["-p", f"{k}:={v}"]
    return cmd


def start(cmd, env, log):
    import subprocess

    fh = open(log, "w", encoding="utf-8")
    return subprocess.Popen(cmd, env=env, stdout=fh, stderr=subprocess.STDOUT, start_new_session=True)


def fake_env(env, **extra):
    env = dict(env)
    env["PYTHONPATH"] = HELPERS + os.pathsep + env["PYTHONPATH"]
    env.update({k: str(v) for k, v in extra.items()})
    return env


def stop_all(procs, timeout=10):
    import signal
    import subprocess

    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    for p in procs:
        try:
            p.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
