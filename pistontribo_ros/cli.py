"""``pistontribo``: one command for the co-simulation (no ROS launch package needed).

    pistontribo run [--config FILE] [--output DIR] [--start-deg A] [--end-deg B] [--step-deg D]
                    [--mesh NXxNY] [--gas model|FILE] [--no-warmup] [--domain-id N] ...
    pistontribo inspect BAG [...]      (pistontribo_ros.tools.inspect)

``run`` validates everything (config file + overrides, gas file) before any node starts (exit
code 2 and an error naming the argument and the parameter key), writes the effective params file
into the output directory, starts recorder_node, two lubrication_node (major, minor), the
bench_replay_node when ``--gas`` is a bench file (CSV or MCAP bag; the dynamics then takes the gas
pressure from the bench topics), and dynamics_node, each as ``<node> --ros-args --params-file
OUT/params.yaml``; shows a progress bar from ``/piston/state``; stops the nodes (SIGINT, then
SIGTERM, then SIGKILL, with timeouts; a second Ctrl-C or SIGTERM meanwhile does not cut this
short); prints where the bag is and a short summary.  Exit code 0:
window completed; 1: the run failed (the reason is printed, the bag is kept); 2: bad input.

Child environment: RMW_IMPLEMENTATION=rmw_fastrtps_cpp and the shipped shared-memory Fast DDS
profile (FASTRTPS_/FASTDDS_DEFAULT_PROFILES_FILE) unless set by the user; ``--domain-id`` sets
ROS_DOMAIN_ID.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import re
import signal
import subprocess
import sys
import time

from . import __version__, layouts

EXIT_BAD_INPUT = 2
# seconds a dead solver or bench node is left to the dynamics node to report (its own check:
# no publisher for gone_grace_s = 2 s after the 4 s participant lease of config/fastdds_shm.xml)
DEAD_NODE_DEFER_S = 20.0

_ARG_KEYS = {  # CLI argument -> parameter key (for error messages)
    "--start-deg": "simulation.start_deg", "--end-deg": "simulation.end_deg",
    "--step-deg": "simulation.step_deg", "--mesh": "solver.mesh_nx/solver.mesh_ny",
    "--no-warmup": "simulation.warmup", "--gas": "gas.source",
}


class UsageError(Exception):
    pass


def _parser():
    p = argparse.ArgumentParser(prog="pistontribo", description=__doc__.split("\n\n")[0])
    p.add_argument("--version", action="version", version=f"pistontribo_ros {__version__}")
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="run the co-simulation (nodes as processes over DDS) and record a bag")
    r.add_argument("--config", help="ROS 2 params file (default: the shipped config/f1_v10.yaml)")
    r.add_argument("--output", help="output directory (default: runs/<date>_<time>); must not hold a bag")
    r.add_argument("--start-deg", type=float, help="window start, crank deg from firing TDC")
    r.add_argument("--end-deg", type=float, help="window end, crank deg")
    r.add_argument("--step-deg", type=float, help="crank step, deg")
    r.add_argument("--mesh", help="lubrication mesh per side, NXxNY (axial x circumferential), e.g. 225x23 (default: the config's solver.mesh_nx x mesh_ny)")
    r.add_argument("--gas", default=None,
                   help="'model' (config), a bench CSV (crank_angle_deg,pressure_Pa) or an MCAP bag of "
                        "/bench/cylinder_pressure + /bench/crank, replayed by bench_replay_node")
    r.add_argument("--no-warmup", action="store_true", help="skip the periodic warm-up")
    r.add_argument("--domain-id", type=int, help="ROS_DOMAIN_ID for the nodes (0-232)")
    r.add_argument("--full-precision", action="store_true", help="also publish float64 fields (*_f64)")
    r.add_argument("--field-every", type=int, default=1, help="publish fields every N converged steps")
    r.add_argument("--exchange-timeout", type=float, default=30.0,
                   help="s without a reaction before the trial is resent (default 30, at up to 450x45; "
                        "scaled with the mesh node count above it)")
    r.add_argument("--timeout", type=float, default=0.0, help="stop the run after this wall time, s (0: none)")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.add_argument("--cosim-module", default="pistontribo_ros.core.cosim", help=argparse.SUPPRESS)
    i = sub.add_parser("inspect", help="summarise a bag (tables, CSV, plots)", add_help=False)
    i.add_argument("rest", nargs=argparse.REMAINDER)
    return p


def main(argv=None):
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "inspect":
        from .tools.inspect import main as inspect_main  # lazy: matplotlib etc.

        return inspect_main(argv[1:])
    args = _parser().parse_args(argv)
    try:
        plan = prepare(args, argv)
    except UsageError as exc:
        print(f"pistontribo run: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return execute(plan)


# ----------------------------------------------------------------------------- validation
def _mesh(text):
    m = re.fullmatch(r"\s*(\d+)\s*[xX]\s*(\d+)\s*", text or "")
    if not m:
        raise UsageError(f"--mesh ({_ARG_KEYS['--mesh']}): expected NXxNY such as 450x45, got {text!r}")
    return int(m.group(1)), int(m.group(2))


def prepare(args, argv) -> dict:
    """Validate the whole run and write OUT/params.yaml + OUT/run_context.json (no node started)."""
    from .core.config import default_config_path, load_config, to_flat_dict
    from .core.errors import ConfigError, PistonTriboError

    try:
        config = os.path.abspath(args.config) if args.config else default_config_path()
    except ConfigError as exc:
        raise UsageError(str(exc)) from None
    if args.config and not os.path.isfile(config):
        raise UsageError(f"--config: file not found: {args.config}")
    ov = {}
    if args.start_deg is not None:
        ov["simulation.start_deg"] = args.start_deg
    if args.end_deg is not None:
        ov["simulation.end_deg"] = args.end_deg
    if args.step_deg is not None:
        ov["simulation.step_deg"] = args.step_deg
    if args.mesh is not None:
        ov["solver.mesh_nx"], ov["solver.mesh_ny"] = _mesh(args.mesh)
    if args.no_warmup:
        ov["simulation.warmup"] = False
    for name, val in (("--start-deg", args.start_deg), ("--end-deg", args.end_deg), ("--step-deg", args.step_deg)):
        if val is not None and not math.isfinite(val):
            raise UsageError(f"{name} ({_ARG_KEYS[name]}): must be finite, got {val}")
    if args.domain_id is not None and not 0 <= args.domain_id <= 232:
        raise UsageError(f"--domain-id: must be in 0..232, got {args.domain_id}")
    if args.field_every < 1:
        raise UsageError(f"--field-every: must be >= 1, got {args.field_every}")
    if args.exchange_timeout <= 0:
        raise UsageError(f"--exchange-timeout: must be positive, got {args.exchange_timeout}")
    bench = None
    if args.gas not in (None, "model"):
        gas = os.path.abspath(args.gas)
        if not os.path.exists(gas):
            raise UsageError(f"--gas ({_ARG_KEYS['--gas']}): file not found: {args.gas}")
        try:
            from .nodes.bench_replay_node import load_bench_cycle
        except ImportError:  # pragma: no cover - rclpy missing
            load_bench_cycle = None
        if load_bench_cycle is not None:
            try:
                load_bench_cycle(gas)
            except PistonTriboError as exc:
                raise UsageError(f"--gas: {exc}") from None
        bench = gas
    elif args.gas == "model":
        ov["gas.source"] = "model"
    try:
        cfg = load_config(config, overrides=ov)
    except ConfigError as exc:
        arg = next((a for a, k in _ARG_KEYS.items() if exc.key in k.split("/")), None)
        where = f"{arg} ({exc.key})" if arg and any(k == exc.key for k in ov) else f"{exc.key} in {config}"
        raise UsageError(f"{where}: {exc.reason}") from None
    sim = cfg.simulation
    nsteps = (sim.end_deg - sim.start_deg) / sim.step_deg
    if abs(nsteps - round(nsteps)) > 1e-6:
        raise UsageError(f"--step-deg (simulation.step_deg): {sim.step_deg:g} deg does not divide the window "
                         f"{sim.start_deg:g}..{sim.end_deg:g} deg")
    if sim.warmup and abs(round(720.0 / sim.warmup_step_deg) * sim.warmup_step_deg - 720.0) > 1e-9:
        raise UsageError(f"simulation.warmup_step_deg in {config}: must divide 720 deg")

    out = os.path.abspath(args.output or os.path.join("runs", time.strftime("%Y%m%d_%H%M%S")))
    bag = os.path.join(out, "bag")
    if os.path.exists(bag):
        raise UsageError(f"--output: {out} already holds a bag ({bag}); choose another directory")
    try:
        os.makedirs(os.path.join(out, "logs"), exist_ok=True)
    except OSError as exc:
        raise UsageError(f"--output: cannot create {out}: {exc}") from None

    from .nodes._common import params_yaml_text

    flat = to_flat_dict(cfg)
    params = os.path.join(out, "params.yaml")
    header = (f"# Effective parameters of this run, written by pistontribo {__version__}\n"
              f"# from {config}\n# command: pistontribo {' '.join(argv)}\n")
    with open(params, "w", encoding="utf-8") as fh:
        fh.write(header + params_yaml_text(flat, {"use_sim_time": True}))
    load_config(params)  # the file the nodes read validates exactly like the source
    ctx = {"command_line": ["pistontribo", *argv], "config_source": config, "bench": bench,
           "output": out, "package_version": __version__}
    ctx_path = os.path.join(out, "run_context.json")
    with open(ctx_path, "w", encoding="utf-8") as fh:
        json.dump(ctx, fh, indent=1)
    return {"args": args, "cfg": cfg, "out": out, "bag": bag, "params": params, "ctx": ctx_path,
            "bench": bench, "nsteps": int(round(nsteps))}


# ----------------------------------------------------------------------------- execution
def _node_cmd(module, params, extra=()):
    cmd = [sys.executable, "-m", f"pistontribo_ros.nodes.{module}", "--ros-args", "--params-file", params]
    for kv in extra:
        cmd += ["-p", kv]
    return cmd


def _stop(procs, order, sig_timeout=10.0):
    """SIGINT, then SIGTERM, then SIGKILL each still-running process, in order."""
    for name in order:
        p = procs.get(name)
        if p is None or p.poll() is not None:
            continue
        for sig, wait_s in ((signal.SIGINT, sig_timeout), (signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0)):
            try:
                p.send_signal(sig)
            except ProcessLookupError:
                break
            try:
                p.wait(timeout=wait_s)
                break
            except subprocess.TimeoutExpired:
                continue


def execute(plan) -> int:
    from .nodes._env import node_env

    args, out, params = plan["args"], plan["out"], plan["params"]
    env = node_env(domain_id=args.domain_id)
    os.environ.update({k: v for k, v in env.items() if k.startswith(("ROS_", "RMW_", "FASTRTPS_", "FASTDDS_"))})
    logs = os.path.join(out, "logs")
    common = ["use_sim_time:=true"]
    # timeouts grow with the mesh (a solve's cost does): x1 up to 450x45, x16 at 1800x180
    scale = max(1.0, plan["cfg"].solver.mesh_nx * plan["cfg"].solver.mesh_ny / (450.0 * 45.0))
    cosim = [f"cosim_module:={args.cosim_module}"]
    specs = [("recorder", _node_cmd("recorder_node", params, common + [f"bag_path:={plan['bag']}"]))]
    for side in ("major", "minor"):
        specs.append((f"lubrication_{side}", _node_cmd(
            "lubrication_node", params, common + [f"side:={side}", "wait_for_recorder:=true",
                                                  f"field_every_n_steps:={args.field_every}",
                                                  f"full_precision:={'true' if args.full_precision else 'false'}"] + cosim)))
    if plan["bench"]:
        specs.append(("bench_replay", _node_cmd("bench_replay_node", params, common + [
            f"source:={plan['bench']}", "min_subscribers:=2"])))
    specs.append(("dynamics", _node_cmd("dynamics_node", params, common + [
        "wait_for_recorder:=true", f"params_file:={params}", f"run_context_file:={plan['ctx']}",
        f"gas_input:={'bench' if plan['bench'] else 'model'}",
        f"exchange_timeout_s:={args.exchange_timeout * scale}", f"first_timeout_s:={300.0 * scale}"] + cosim)))

    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from .nodes import _msgs as M

    # the two sides solve in parallel: give each lubrication process half the cores for numba
    # (oversubscribed numba threads were measured 15x slower on 2 cores), unless the user chose
    lub_env = dict(env)
    lub_env.setdefault("NUMBA_NUM_THREADS", str(max(1, (os.cpu_count() or 2) // 2)))
    procs, logfiles = {}, {}

    # SIGTERM and Ctrl-C / SIGINT stop the nodes, never orphan them.  The handler only notes the
    # signal, and the loop below raises KeyboardInterrupt between two spins: raised from the
    # handler itself, it could land inside rclpy's C++ calls, which turned it into a RuntimeError
    # ("Unable to convert call argument '0' to Python object", from take_message) that skipped
    # the interrupted exit (test_cli_a_second_signal_during_shutdown_still_stops_every_node).
    # SIGINT explicitly too: Python installs its KeyboardInterrupt handler only if SIGINT was not
    # ignored at start-up, and a job started in the background of a non-interactive shell
    # (`pistontribo run &` in a script, a supervisor's shell) inherits SIGINT ignored - a SIGINT
    # then left the run going to its end (seen in that test under such a shell).
    stop_signals = []

    def _stop_signal(signum, _frame):
        stop_signals.append(signum)

    def spin(timeout_s):
        rclpy.spin_once(node, timeout_sec=timeout_s)
        if stop_signals:
            raise KeyboardInterrupt

    signal.signal(signal.SIGTERM, _stop_signal)
    signal.signal(signal.SIGINT, _stop_signal)
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("pistontribo_cli")
    # step: index of the last converged step received (None until the first, the initial state)
    prog = {"step": None, "angle": None, "films": _StepFilms(), "t0": None, "warmup": None, "status": None}
    from std_msgs.msg import Float64MultiArray, String

    def on_state(msg):
        _take_state(prog, M.record_from_msg(msg))

    def on_reaction(side, msg):
        rec = M.record_from_msg(msg)
        prog["films"].add(side, rec["step"], rec["iteration"], rec["min_film_m"], rec.get("converged", 1.0) >= 0.5)

    node.create_subscription(Float64MultiArray, layouts.STATE, on_state, M.topic_qos(layouts.STATE))
    for side in ("major", "minor"):
        node.create_subscription(Float64MultiArray, layouts.side_topic(side, "reaction"),
                                 lambda msg, side=side: on_reaction(side, msg),
                                 M.topic_qos(layouts.side_topic(side, "reaction")))
    node.create_subscription(String, layouts.WARMUP, lambda m: prog.__setitem__("warmup", json.loads(m.data)),
                             M.qos("latched"))
    node.create_subscription(String, layouts.RUN_STATUS, lambda m: prog.__setitem__("status", json.loads(m.data)),
                             M.qos("latched"))
    rc, reason = 1, None
    tty = sys.stdout.isatty() and not args.quiet
    t_start, last_print = time.monotonic(), 0.0
    print(f"pistontribo run: output {out}\n  params {params}\n  nodes: {', '.join(n for n, _ in specs)}"
          f" (ROS_DOMAIN_ID={env.get('ROS_DOMAIN_ID', '0')}, {env['RMW_IMPLEMENTATION']})", flush=True)
    from .core.cosim import steady_start_warning
    warn = steady_start_warning(plan["cfg"])
    if warn:
        print(f"  warning: {warn}", flush=True)
    try:
        for name, cmd in specs:
            logfiles[name] = open(os.path.join(logs, f"{name}.log"), "w", encoding="utf-8")
            procs[name] = subprocess.Popen(cmd, env=lub_env if name.startswith("lubrication") else env,
                                           stdout=logfiles[name], stderr=subprocess.STDOUT,
                                           stdin=subprocess.DEVNULL, start_new_session=True)
        with open(os.path.join(logs, "pids.json"), "w", encoding="utf-8") as fh:
            json.dump({"cli": os.getpid(), **{n: p.pid for n, p in procs.items()}}, fh)
        died = {}  # node name -> time its exit was first seen
        while True:
            spin(0.1)
            dyn = procs["dynamics"].poll()
            if dyn is not None:
                # drain the last state messages, then decide
                t_end = time.monotonic() + 1.0
                while time.monotonic() < t_end:
                    spin(0.05)
                rc = 0 if dyn == 0 else 1
                if dyn != 0:
                    reason = (prog["status"] or {}).get("reason") or _last_error(logs, "dynamics") \
                        or f"dynamics_node exited with code {dyn}"
                break
            # The solver and bench nodes exit once the dynamics node has announced the end; one
            # that dies while the run is under way is left to the dynamics node for a while (it
            # names the exchange it was waiting for), and if the dynamics node has not ended the
            # run by then (it finds the node gone through the DDS graph, which a loaded machine
            # can delay), the CLI ends it itself
            now = time.monotonic()
            for n, p in procs.items():
                if n != "dynamics" and p.poll() is not None:
                    died.setdefault(n, now)
            state = (prog["status"] or {}).get("state")
            dead = [(n, procs[n].returncode) for n, t_dead in died.items()
                    if not (n.startswith(("lubrication", "bench")) and state is not None
                            and (state != "started" or now - t_dead < DEAD_NODE_DEFER_S))]
            if dead:
                name, code = dead[0]
                what = (f"lubrication node of side {name.split('_', 1)[1]}" if name.startswith("lubrication")
                        else f"{name} node")
                reason = f"{what} exited with code {code} during the run" + _tail(logs, name)
                rc = 1
                break
            if args.timeout and now - t_start > args.timeout:
                reason, rc = f"--timeout: {args.timeout:g} s elapsed", 1
                break
            if not args.quiet and (now - last_print > (0.2 if tty else 5.0)):
                last_print = now
                _progress(prog, plan["nsteps"], tty)
    except KeyboardInterrupt:
        reason, rc = "interrupted (Ctrl-C / SIGTERM)", 1
    finally:
        # The clean-up below stops every node within bounded waits; a second SIGTERM or Ctrl-C
        # must not abort it (it raised KeyboardInterrupt here and left the solvers and the
        # recorder running with the bag open).  SIGKILL still ends the CLI at once.
        def _late(_signum, _frame):
            print("pistontribo: stopping the nodes (the recorder last), please wait", file=sys.stderr, flush=True)

        signal.signal(signal.SIGTERM, _late)
        signal.signal(signal.SIGINT, _late)
        if tty:
            _progress(prog, plan["nsteps"], tty)
            print()
        # dynamics first (so the others see the end), then the solvers, the replay, the recorder last
        _stop(procs, ["dynamics"], 5.0)
        t_end = time.monotonic() + 5.0
        while time.monotonic() < t_end and any(procs[n].poll() is None for n in procs if n != "recorder"):
            rclpy.spin_once(node, timeout_sec=0.05)
        _stop(procs, [n for n in procs if n not in ("dynamics", "recorder")], 5.0)
        time.sleep(0.5)
        _stop(procs, ["recorder"], 30.0)
        for f in logfiles.values():
            f.close()
        node.destroy_node()
        rclpy.try_shutdown()
    _summary(plan, prog, rc, reason, procs)
    return rc


def _tail(logs, name, n=3):
    try:
        with open(os.path.join(logs, f"{name}.log"), encoding="utf-8", errors="replace") as fh:
            lines = [ln.rstrip() for ln in fh if ln.strip()]
    except OSError:
        return ""
    return ("; last log lines: " + " | ".join(lines[-n:])) if lines else ""


def _last_error(logs, name):
    try:
        with open(os.path.join(logs, f"{name}.log"), encoding="utf-8", errors="replace") as fh:
            errs = [ln.strip() for ln in fh if "ERROR" in ln or "error:" in ln]
    except OSError:
        return None
    return errs[-1] if errs else None


def _take_state(prog, rec):
    """A /piston/state record advances the progress to its step, unless it is the last state of
    a step that did not converge (eq. 22; converged = 0), which the dynamics node publishes
    before it stops: the summary then names the step before it as the last converged one."""
    if rec.get("converged", 1.0) < 0.5:
        return
    prog["step"], prog["angle"] = int(rec["step"]), math.degrees(rec["crank_angle_rad"])
    if prog["t0"] is None:
        prog["t0"] = time.monotonic()


class _StepFilms:
    """The minimum film over the window, counted as `pistontribo inspect` counts it: from each
    side's converged reaction of each step (the exchange with the highest iteration), not from
    the dynamics' trial states, whose films a later exchange of the same step corrects (a
    1800x180 run printed 0.102 um, a trial of step 4, while every converged film stayed above
    0.175 um).  While a step is still iterating its latest exchange stands in for it.  It also
    counts each side's solves and names those that did not converge (a resent reaction counts
    once)."""

    def __init__(self):
        self._latest = {}  # (side, step) -> (iteration, min_film_m)
        self._solves = {}  # (side, step, iteration) -> converged

    def add(self, side, step, iteration, min_film_m, converged=True):
        key = (side, int(step))
        have = self._latest.get(key)
        if have is None or iteration >= have[0]:
            self._latest[key] = (iteration, min_film_m)
        self._solves[(side, int(step), int(iteration))] = bool(converged)

    def solves_line(self):
        """'side solves: ...' for the summary, or None before any reaction."""
        if not self._solves:
            return None
        parts, bad_any = [], False
        for side in sorted({k[0] for k in self._solves}):
            keys = sorted(k for k in self._solves if k[0] == side)
            bad = [k for k in keys if not self._solves[k]]
            bad_any = bad_any or bool(bad)
            txt = f"{side} {len(keys)}"
            if bad:
                txt += f" ({len(bad)} not converged: {layouts.exchanges_text((n, i) for _, n, i in bad)})"
            parts.append(txt)
        tail = "; the dynamics iterated on with those reactions" if bad_any else ", every one converged"
        return "side solves: " + ", ".join(parts) + tail

    def min_film_m(self, upto_step=None):
        """Over every step so far, or over the steps 0..upto_step (the converged ones)."""
        films = [f for (_, step), (_, f) in self._latest.items()
                 if math.isfinite(f) and (upto_step is None or step <= upto_step)]
        return min(films) if films else math.inf


def _progress(prog, nsteps, tty):
    step = prog["step"] or 0
    frac = min(1.0, step / nsteps) if nsteps else 0.0
    width = 30
    bar = "#" * int(frac * width) + "-" * (width - int(frac * width))
    rate = step / (time.monotonic() - prog["t0"]) if prog["t0"] and step else 0.0
    if prog["angle"] is not None:
        ang = f"{prog['angle']:7.1f} deg"
    else:  # before step 0's state: the warm-up, then (paper mesh: minutes) the lead-in and step 0
        w = prog.get("warmup")
        ang = f"{'warm-up/start' if w is None else 'lead-in/step 0' if w.get('lead_in') else 'step 0':>16}"
    h = prog["films"].min_film_m()
    film = f"{h * 1e6:6.2f} um" if math.isfinite(h) else "     - um"
    line = f"[{bar}] {step}/{nsteps} crank {ang}  {rate:5.2f} steps/s  min film {film}"
    print(("\r" + line) if tty else line, end="" if tty else "\n", flush=True)


def _summary(plan, prog, rc, reason, procs):
    bag = plan["bag"]
    print(f"bag: {bag}" + ("" if os.path.exists(os.path.join(bag, "metadata.yaml")) else
                           "  (no metadata.yaml: the recorder did not close it; readable with "
                           "pistontribo_ros.tools.bagio / pistontribo inspect)"))
    st = prog.get("status") or {}
    if rc == 0:
        print(f"run completed: {st.get('steps', prog['step'] or 0)} steps in {st.get('wall_time_s', 0):.1f} s "
              f"({st.get('s_per_step') or 0:.3f} s/step, {st.get('trials', 0)} exchanges)")
    else:
        print(f"run FAILED: {reason or st.get('reason') or 'unknown reason'}", file=sys.stderr)
        last = ("no step converged yet (stopped while solving the initial state)" if prog["step"] is None
                else f"last converged step {prog['step']}")
        print(f"  {last}; logs in {os.path.join(plan['out'], 'logs')}", file=sys.stderr)
    # the converged steps only (a failed step's trials are not)
    film = prog["films"].min_film_m(-1 if prog["step"] is None else prog["step"])
    if math.isfinite(film):
        note = " (< 0: the rigid skirt gap closed, asperities carry load there)" if film < 0 else ""
        print(f"minimum film over the window: {film * 1e6:.3f} um{note}")
    solves = prog["films"].solves_line()
    if solves:
        print(solves)
    w = prog.get("warmup")
    if w and not w.get("disabled"):
        print(f"warm-up: {w.get('cycles')} cycles, converged={w.get('converged')}, last change "
              f"{(w.get('changes_m') or [float('nan')])[-1] * 1e6:.3f} um (tol {w.get('tolerance_m', 0) * 1e6:.3f} um)")
        lead = w.get("lead_in") or []
        if lead:
            angles = [s.get("crank_angle_rad", float("nan")) for s in lead]
            print(f"step 0 after {layouts.lead_in_text(angles)} on the window's mesh")
        else:
            print("step 0 solved steady (no lead-in: simulation.lead_in_steps 0)")
    elif w:
        print("warm-up: off (step 0 solved steady from the still piston)")
    codes = {n: p.returncode for n, p in procs.items()}
    print("node exit codes: " + ", ".join(f"{n}={c}" for n, c in codes.items()))


if __name__ == "__main__":
    raise SystemExit(main())
