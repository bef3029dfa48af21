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


def test_serial_twins_are_cached_apart_from_their_parallel_kernels(tmp_path):
    # numba's disk cache does not key on parallel=True: a serial twin compiled from the parallel
    # kernel's own function object shared its cache entry, and later processes ran one compiled
    # version (the serial one, measured) for both
    code = (
        "import numpy as np\n"
        "from pistontribo_ros.core import reynolds as R\n"
        "ny, nx = 4, 6\n"
        "B = np.zeros((ny, nx, 3)); r = np.zeros((ny, nx)); e = np.zeros((ny, nx)); o = np.zeros((ny, nx))\n"
        "R._residual_op_tri_s(B, B, B, r, e, o)\n"
        "R._residual_op_tri(B, B, B, r, e, o)\n"
        "print(R._residual_op_tri_s.py_func.__qualname__, R._residual_op_tri.py_func.__qualname__)\n")
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True).stdout.split()
    assert out == ["_residual_op_tri_s", "_residual_op_tri"]
    index = sorted(p.name.split("-")[0] for p in tmp_path.rglob("reynolds._residual_op_tri*.nbi"))
    assert index == ["reynolds._residual_op_tri", "reynolds._residual_op_tri_s"]
