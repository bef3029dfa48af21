"""Seconds per crank step over DDS (pistontribo run: nodes as processes) against the in-process
coupled loop (core.cosim.run_in_process), at the default mesh and at the paper's 1800x180; plus the
bag size per step.  Targets (issue 4): overhead <= 10 % at the default mesh, <= 3 % at 1800x180.

    .venv/bin/python bench/cosim.py [--steps N] [--start-deg A] [--mesh 450x45 --mesh 1800x180]
                                    [--domain-id N] [--keep DIR]

Per-step wall times exclude the first step of each run (numba compilation, first contact); the
DDS figure is the dynamics node's own per-step wall time (trial -> both reactions -> converged,
including all messages, field images and the recorder running alongside), i.e. start-up and
warm-up are excluded on both sides (warm-up is off here).  Figures are medians and means.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, ROOT)


STAND_IN = os.path.join(ROOT, "test", "ros_helpers")


def in_process(mesh, start, steps, step_deg, stand_in=False):
    from pistontribo_ros.core.config import default_config_path, load_config

    if stand_in:
        sys.path.insert(0, STAND_IN)
        from fake_cosim import CoupledStepper, SideSolver  # noqa: F401
        import fake_cosim
        from pistontribo_ros.core import cosim as real

        def run_in_process(cfg, on_step=None):  # the real loop, with the stand-in solve
            saved = real.SideSolver
            real.SideSolver = fake_cosim.SideSolver
            try:
                return real.run_in_process(cfg, on_step=on_step)
            finally:
                real.SideSolver = saved
    else:
        from pistontribo_ros.core.cosim import run_in_process

    cfg = load_config(default_config_path(), overrides={
        "solver.mesh_nx": mesh[0], "solver.mesh_ny": mesh[1], "simulation.start_deg": start,
        "simulation.end_deg": start + steps * step_deg, "simulation.step_deg": step_deg,
        "simulation.warmup": False})
    walls, t = [], [time.perf_counter()]

    def on_step(rec, _sides):
        now = time.perf_counter()
        walls.append(now - t[0])
        t[0] = now
        if not stand_in:
            print(f"  in-process {mesh[0]}x{mesh[1]} step {int(rec['step'])}: {walls[-1]:.2f} s", flush=True)

    run = run_in_process(cfg, on_step=on_step)
    if not run.success:
        raise SystemExit(f"in-process run failed: {run.message}")
    return walls


def over_dds(mesh, start, steps, step_deg, out, domain, stand_in=False):
    env = dict(os.environ)
    cmd = [sys.executable, "-m", "pistontribo_ros.cli", "run", "--output", out, "--mesh", f"{mesh[0]}x{mesh[1]}",
           "--start-deg", str(start), "--end-deg", str(start + steps * step_deg), "--step-deg", str(step_deg),
           "--no-warmup", "--quiet", "--domain-id", str(domain)]
    if stand_in:
        cmd += ["--cosim-module", "fake_cosim"]
        env["PYTHONPATH"] = STAND_IN + os.pathsep + ROOT + os.pathsep + env.get("PYTHONPATH", "")
    t0 = time.perf_counter()
    print(f"  DDS: {' '.join(cmd)}", flush=True)
    r = subprocess.run(cmd, capture_output=True, text=True, env=env)
    total = time.perf_counter() - t0
    if r.returncode != 0:
        raise SystemExit(f"DDS run failed ({' '.join(cmd)}):\n{r.stdout}\n{r.stderr}")
    from pistontribo_ros import layouts
    from pistontribo_ros.tools import bagio

    status = None
    for _t, _ty, _ts, m in bagio.iter_messages(os.path.join(out, "bag"), topics=[layouts.RUN_STATUS]):
        d = json.loads(m.data)
        if d.get("state") in ("finished", "failed"):
            status = d
    mcap = bagio.find_mcap(os.path.join(out, "bag"))
    return status["step_wall_s"], os.path.getsize(mcap), total


def _stats(walls):
    w = walls[1:] if len(walls) > 1 else walls
    return statistics.median(w), statistics.fmean(w)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=10)
    ap.add_argument("--start-deg", type=float, default=-5.0)
    ap.add_argument("--step-deg", type=float, default=1.0)
    ap.add_argument("--mesh", action="append", help="NXxNY (repeatable; default 450x45 and 1800x180)")
    ap.add_argument("--domain-id", type=int, default=int(os.environ.get("ROS_DOMAIN_ID", "77")))
    ap.add_argument("--keep", help="keep the run directories here")
    ap.add_argument("--stand-in", action="store_true",
                    help="replace the lubrication solve by the zero-cost test stand-in (test/ros_helpers/"
                         "fake_cosim.py): measures the pure DDS cost per step at the mesh's array sizes")
    a = ap.parse_args()
    meshes = [tuple(int(v) for v in m.lower().split("x")) for m in (a.mesh or ["450x45", "1800x180"])]
    base = a.keep or tempfile.mkdtemp(prefix="pistontribo_bench_")
    rows = []
    for mesh in meshes:
        ip = in_process(mesh, a.start_deg, a.steps, a.step_deg, a.stand_in)
        out = os.path.join(base, f"dds_{mesh[0]}x{mesh[1]}_{int(time.time())}")
        dds, size, total = over_dds(mesh, a.start_deg, a.steps, a.step_deg, out, a.domain_id, a.stand_in)
        (ipm, ipa), (ddm, dda) = _stats(ip), _stats(dds)
        rows.append((mesh, ipm, ipa, ddm, dda, size / (a.steps + 1), total))
        print(f"mesh {mesh[0]}x{mesh[1]}{' (stand-in solve)' if a.stand_in else ''}: in-process {ipm:.4f} s/step "
              f"(mean {ipa:.4f}), DDS {ddm:.4f} s/step "
              f"(mean {dda:.4f}), overhead {100 * (ddm / ipm - 1):+.1f} % (median) {100 * (dda / ipa - 1):+.1f} % "
              f"(mean); bag {size / (a.steps + 1) / 1e6:.3f} MB/step; whole pistontribo run {total:.1f} s",
              flush=True)
    print("\nmesh        in-process s/step   DDS s/step   overhead   bag MB/step")
    for mesh, ipm, _ipa, ddm, _dda, per, _tot in rows:
        target = 10.0 if mesh[0] * mesh[1] < 1800 * 180 else 3.0
        print(f"{mesh[0]:>4}x{mesh[1]:<6} {ipm:14.4f} {ddm:14.4f} {100 * (ddm / ipm - 1):+9.1f} %"
              f" {per / 1e6:10.3f}    (target <= {target:g} %)")
    print(f"(steps per run: {a.steps} from {a.start_deg:g} deg, first step excluded; runs in {base}"
          f"{'; stand-in solve: absolute DDS cost per step = DDS - in-process' if a.stand_in else ''})")


if __name__ == "__main__":
    main()
