"""The core sets libgomp's spin count before numba loads it (see pistontribo_ros/core/__init__.py)."""
import os
import subprocess
import sys

CODE = "import os, pistontribo_ros.core; print(os.environ['GOMP_SPINCOUNT'])"


def _run(env):
    return subprocess.run([sys.executable, "-c", CODE], env=env, capture_output=True, text=True,
                          check=True).stdout.strip()


def test_core_sets_a_short_openmp_spin_unless_the_user_chose_one():
    env = {k: v for k, v in os.environ.items() if k != "GOMP_SPINCOUNT"}
    assert _run(env) == "3000"
    assert _run(dict(env, GOMP_SPINCOUNT="INFINITY")) == "INFINITY"
