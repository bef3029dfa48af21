"""Secondary motion over one engine cycle with a stand-in reaction, and its summary table.

    python -m pistontribo_ros.tools.dynamics_summary [--config FILE] [--step-deg D]

Runs the Newmark secondary dynamics of ``core/dynamics.py`` on the given params file over a
whole four-stroke cycle (-360 .. 360 deg from firing TDC) with the linear spring-damper
reaction of ``spring_damper_reaction`` in place of the film solver, and prints the extremes of
e_t, e_b and the tilt with the crank angles where they occur.
"""

from __future__ import annotations

import argparse
import math
import sys

import numpy as np

from ..core.config import default_config_path, load_config
from ..core.dynamics import simulate, spring_damper_reaction
from ..core.errors import PistonTriboError


def summary_rows(run):
    """(name, unit, min, angle_of_min_deg, max, angle_of_max_deg) for each secondary-motion output."""
    deg = np.degrees(run.theta_rad)
    for name, unit, scale, values in (
        ("e_t", "um", 1e6, run.e_t_m), ("e_b", "um", 1e6, run.e_b_m), ("tilt", "mrad", 1e3, run.tilt_rad),
        ("side force F_s", "N", 1.0, run.side_force_N), ("reaction F_h", "N", 1.0, run.reaction_force_N),
    ):
        i, j = int(np.argmin(values)), int(np.argmax(values))
        yield name, unit, values[i] * scale, deg[i], values[j] * scale, deg[j]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="pistontribo dynamics", description=__doc__.split("\n\n")[0])
    ap.add_argument("--config", default=None, help="ROS 2 params file (default: shipped config/f1_v10.yaml)")
    ap.add_argument("--step-deg", type=float, default=1.0, help="crank step, deg (default 1)")
    args = ap.parse_args(argv)
    try:
        cfg = load_config(args.config or default_config_path())
        if not args.step_deg > 0:
            raise PistonTriboError("--step-deg: must be positive")
        run = simulate(cfg, spring_damper_reaction(cfg), math.radians(-360.0), math.radians(360.0),
                       math.radians(args.step_deg))
    except PistonTriboError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"Secondary motion over one cycle, {cfg.engine.speed_rpm:.0f} rpm, step {args.step_deg:g} deg, "
          f"reaction: linear spring-damper stand-in")
    print(f"{'quantity':<16}{'unit':<6}{'min':>12}{'at deg':>9}{'max':>12}{'at deg':>9}")
    for name, unit, lo, at_lo, hi, at_hi in summary_rows(run):
        print(f"{name:<16}{unit:<6}{lo:>12.4g}{at_lo:>9.1f}{hi:>12.4g}{at_hi:>9.1f}")
    print(f"steps: {len(run.theta_rad) - 1}, all converged (eq. 22): {run.success}, "
          f"mean iterations: {np.mean(run.iterations[1:]):.2f}")
    return 0 if run.success else 1


if __name__ == "__main__":
    sys.exit(main())
