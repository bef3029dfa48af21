"""Shared fixtures of the node tests: isolated ROS domain per test, localhost only."""
import os
import random
import sys

import pytest

from pistontribo_ros.nodes._env import node_env

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
HELPERS = os.path.join(ROOT, "test", "ros_helpers")
PY = sys.executable
_USED_DOMAINS = set()


def _fresh_domain():
    rng = random.Random(os.getpid() ^ int.from_bytes(os.urandom(4), "little"))
    while True:
        d = rng.randint(100, 200)
        if d not in _USED_DOMAINS:
            _USED_DOMAINS.add(d)
            return d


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
