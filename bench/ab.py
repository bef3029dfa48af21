"""A/B speed comparison of two versions of the solver with bench/solver.py, runs alternated.

Timings on this machine spread by about +-15 % between back-to-back processes of the same
code, and a change can move the iteration counts of the bench's own warm-start states while
leaving those of another script's states alone.  So a change is judged here: the base
revision is checked out into a temporary git worktree, and this checkout's ``bench/solver.py
--no-naive`` (copied into the worktree, so both sides run the same cases with their own
``pistontribo_ros``) runs against it and against this checkout (the working tree, uncommitted
edits included) in the order A B B A A B ... (drift cancels).  Printed per case: the median wall ms of
each side over the runs with its range, the ratio B / A, and the Newton / linear iterations
of each run (they must agree for a pure speed change).

Usage: python bench/ab.py [--base REV] [--runs N] [--mesh NXxNY ...] [--kind rigid|elastic ...]
                          [--repeats N]
(default: --base HEAD, 3 runs per side, every bench mesh and kind, 7 repeats per run).
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
ROW = re.compile(r"^\s*(\d+)x(\d+)\s+\d+\s+([\d.]+)\s+([\d.]+)\s+(\d+)\s+(\d+)\s+([yN])\s+([-\d.naninf]+)")


def parse_bench(text):
    """Yield (kind, mesh, wall_ms, nit, lin, ok, load_N) for each table row of a solver.py output."""
    kind = None
    for line in text.splitlines():
        if line.startswith("## "):
            kind = line[3:].split()[0]
            continue
        m = ROW.match(line)
        if m and kind:
            nx, ny, wall, _cpu, nit, lin, ok, load = m.groups()
            yield kind, f"{nx}x{ny}", float(wall), int(nit), int(lin), ok == "y", float(load)


def run_bench(script, bench_args):
    """Run a copy of solver.py (it imports the pistontribo_ros of the tree it sits in) with
    --no-naive and bench_args; return its parsed rows."""
    tree = os.path.dirname(os.path.dirname(script))
    cmd = [sys.executable, script, "--no-naive", *bench_args]
    done = subprocess.run(cmd, cwd=tree, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"bench failed in {tree} (exit {done.returncode}):\n{done.stderr[-2000:]}")
    rows = list(parse_bench(done.stdout))
    if not rows:
        raise SystemExit(f"no bench rows parsed from the output in {tree}:\n{done.stdout[-2000:]}")
    return rows


def alternate(scripts, runs, bench_args):
    """Yield (side, rows) for side in A B B A A B ... (runs per side)."""
    order = []
    for i in range(runs):
        order += ["A", "B"] if i % 2 == 0 else ["B", "A"]
    for side in order:
        yield side, run_bench(scripts[side], bench_args)


def summarise(results):
    """Yield one printable line per (kind, mesh) from {side: [rows of each run]}."""
    cases = [(k, m) for k, m, *_ in results["A"][0]] if results["A"] else []
    for kind, mesh in cases:
        per = {}
        for side in ("A", "B"):
            walls, its = [], []
            for rows in results[side]:
                for k, m, wall, nit, lin, ok, load in rows:
                    if (k, m) == (kind, mesh):
                        walls.append(wall)
                        its.append(f"{nit}/{lin}" + ("" if ok else "!"))
            per[side] = (walls, its)
        (wa, ia), (wb, ib) = per["A"], per["B"]
        if not wa or not wb:
            continue
        ma, mb = statistics.median(wa), statistics.median(wb)
        yield (f"{kind:>7} {mesh:>9}  A {ma:9.1f} ms [{min(wa):.1f}-{max(wa):.1f}] {' '.join(ia):<16}"
               f"  B {mb:9.1f} ms [{min(wb):.1f}-{max(wb):.1f}] {' '.join(ib):<16}  B/A {mb / ma:5.3f}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", default="HEAD", help="git revision of side A (default HEAD)")
    ap.add_argument("--runs", type=int, default=3, help="bench runs per side (default 3)")
    ap.add_argument("--mesh", action="append", help="NXxNY, repeatable (passed to solver.py)")
    ap.add_argument("--kind", action="append", choices=("rigid", "elastic"), help="repeatable")
    ap.add_argument("--repeats", type=int, default=7, help="timed solves per bench run")
    args = ap.parse_args(argv)
    if args.runs < 1:
        ap.error("--runs: must be >= 1")
    bench_args = ["--repeats", str(args.repeats)]
    for m in args.mesh or ():
        bench_args += ["--mesh", m]
    for k in args.kind or ():
        bench_args += ["--kind", k]
    rev = subprocess.run(["git", "rev-parse", "--short", args.base], cwd=ROOT, capture_output=True, text=True)
    if rev.returncode != 0:
        ap.error(f"--base: not a git revision here: {args.base!r} ({rev.stderr.strip()})")
    with tempfile.TemporaryDirectory(prefix="pistontribo_ab_") as tmp:
        wt = os.path.join(tmp, "base")
        subprocess.run(["git", "worktree", "add", "--detach", "-q", wt, args.base], cwd=ROOT, check=True)
        try:
            base_script = os.path.join(wt, "bench", "_ab_solver.py")
            shutil.copyfile(os.path.join(HERE, "solver.py"), base_script)
            print(f"# A = {args.base} ({rev.stdout.strip()}, worktree), B = this checkout ({ROOT}); "
                  f"{args.runs} runs per side, alternated; load average {os.getloadavg()[0]:.2f} at start", flush=True)
            results = {"A": [], "B": []}
            for side, rows in alternate({"A": base_script, "B": os.path.join(HERE, "solver.py")}, args.runs,
                                        bench_args):
                results[side].append(rows)
                print(f"  run {side}: " + ", ".join(f"{k} {m} {w:.1f} ms {n}/{li}" for k, m, w, n, li, _, _ in rows),
                      flush=True)
            for line in summarise(results):
                print(line)
            print(f"# load average at end {os.getloadavg()[0]:.2f}")
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", wt], cwd=ROOT)


if __name__ == "__main__":
    main()
