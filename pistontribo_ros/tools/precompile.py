"""Compile (and cache) the numba kernels once, at install time: ``python -m pistontribo_ros.tools.precompile``.

``make venv`` runs it, so the first ``make run`` does not pay the compilation in each of its node
processes.  It runs a two-step coupled window on a coarse mesh (the serial kernels every default
run uses); the parallel twins (meshes of 60,000 nodes and more) compile on their first use.
"""

from __future__ import annotations

import math
import sys
import time


def main(argv=None) -> int:
    from pistontribo_ros.core.config import Config
    from pistontribo_ros.core.cosim import run_in_process

    t0 = time.perf_counter()
    cfg = Config().replace(**{"simulation.warmup": False})
    run = run_in_process(cfg, start_rad=math.radians(-10.0), end_rad=math.radians(-8.0),
                         step_rad=math.radians(1.0), mesh=(120, 12))
    print(f"numba kernels compiled and cached in {time.perf_counter() - t0:.1f} s"
          f"{'' if run.success else ' (the check run did not converge: ' + run.message + ')'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
