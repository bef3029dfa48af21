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
