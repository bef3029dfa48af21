"""Environment of the node processes (no ROS import; used by the CLI, the bench and the tests)."""

from __future__ import annotations

import os
import sys

PROFILE_VARS = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")


def shipped_file(name: str) -> str:
    """A file of the package's config/ directory (source tree or installed share/)."""
    here = os.path.dirname(os.path.abspath(__file__))
    cands = [os.path.normpath(os.path.join(here, "..", "..", "config", name)),
             os.path.join(sys.prefix, "share", "pistontribo_ros", "config", name)]
    for c in cands:
        if os.path.isfile(c):
            return c
    raise FileNotFoundError(f"shipped config/{name} not found (looked in {', '.join(cands)})")


def fastdds_profile() -> str:
    return shipped_file("fastdds_shm.xml")


def node_env(base=None, *, domain_id=None, localhost=True, profile=True) -> dict:
    """Environment for a child node process.

    Unless the user already set them: RMW_IMPLEMENTATION=rmw_fastrtps_cpp and the shared-memory
    Fast DDS profile (both profile variables, Fast DDS 2.x reads FASTRTPS_*, 3.x FASTDDS_*).
    ``domain_id`` sets ROS_DOMAIN_ID; ``localhost`` sets ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
    when the user has not chosen a range.
    """
    env = dict(os.environ if base is None else base)
    env.setdefault("RMW_IMPLEMENTATION", "rmw_fastrtps_cpp")
    if profile and not any(env.get(v) for v in PROFILE_VARS):
        path = fastdds_profile()
        for v in PROFILE_VARS:
            env[v] = path
    if domain_id is not None:
        env["ROS_DOMAIN_ID"] = str(int(domain_id))
    if localhost:
        env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env
