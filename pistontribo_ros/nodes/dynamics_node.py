"""dynamics_node: kinematics, gas force and Newmark secondary dynamics, coupled over DDS.

Thin wrapper of ``core.cosim.CoupledStepper`` (physics in core/).  Sequence:

1. publishes ``/pistontribo/run_info`` (transient local, JSON: params-file text, package
   version, solver settings, command line, window) at once;
2. gas pressure: ``gas_input: model`` takes the core's source (``gas.source``: model or CSV),
   ``gas_input: bench`` builds a 720-deg trace from ``/bench/cylinder_pressure`` +
   ``/bench/crank`` (a replay node or a live bench; waits for one full cycle);
3. periodic warm-up (``simulation.warmup``): whole cycles in-process on the coarse warm-up
   mesh (``core.cosim.warm_up``), reported on ``/pistontribo/warmup`` (transient local) with
   its last ``simulation.lead_in_steps`` states before the window start, which the lubrication
   nodes solve on their mesh as step 0's film history (published before step 0 in every case:
   ``{"disabled": true}`` without a warm-up);
4. waits for both sides (their ``grid`` message) and, with ``wait_for_recorder``, the recorder;
5. each step n: ``/clock`` and the converged state of step n-1 on ``/piston/state``, then trial
   states (n, k) on ``/piston/trial_state`` until both sides' reactions of (n, k) give eq. 22
   convergence.  A reaction of another (n, k) is a duplicate or stale and ignored (warning); a
   missing one makes the node resend the trial after ``exchange_timeout_s`` (longer for the first
   exchange: ``first_timeout_s``, the solver compiles) and stop after ``max_retries`` resends with
   an error naming the side; a side whose node left the ROS graph, or that reports an error on
   its diagnostics topic, stops the run at once.  Exit code 0 = window completed, 1 = failed.
"""

from __future__ import annotations

import json
import math
import os
import socket
import sys
import time

import numpy as np
import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.task import Future
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import Float64MultiArray, String

from .. import __version__, layouts
from ..core.config import to_flat_dict
from ..core.cosim import steady_start_warning
from ..core.errors import PistonTriboError
from ..core.state import SIDES, Reaction
from . import _msgs as M
from ._common import config_from_node, declare_core_params, params_yaml_text


class DynamicsNode(Node):
    def __init__(self):
        super().__init__("dynamics_node")
        declare_core_params(self)
        self.declare_parameter("gas_input", "model")  # model | bench
        self.declare_parameter("exchange_timeout_s", 30.0)
        self.declare_parameter("first_timeout_s", 300.0)
        self.declare_parameter("max_retries", 3)
        self.declare_parameter("startup_timeout_s", 120.0)
        self.declare_parameter("bench_timeout_s", 60.0)
        self.declare_parameter("gone_grace_s", 2.0)
        self.declare_parameter("wait_for_recorder", False)
        self.declare_parameter("params_file", "")
        self.declare_parameter("run_context_file", "")
        # module providing CoupledStepper / warm_up (the core's; tests substitute a stand-in)
        self.declare_parameter("cosim_module", "pistontribo_ros.core.cosim")

        self.cfg = config_from_node(self)
        self.gas_input = self.get_parameter("gas_input").value
        if self.gas_input not in ("model", "bench"):
            raise PistonTriboError(f"gas_input: must be 'model' or 'bench', got {self.gas_input!r}")
        self.timeout_s = float(self.get_parameter("exchange_timeout_s").value)
        self.first_timeout_s = float(self.get_parameter("first_timeout_s").value)
        self.max_retries = int(self.get_parameter("max_retries").value)
        self.done_future = Future()
        self.exit_code = 0
        self.summary = {}

        q = M.topic_qos
        self.pub_clock = self.create_publisher(Clock, layouts.CLOCK, q(layouts.CLOCK))
        self.pub_info = self.create_publisher(String, layouts.RUN_INFO, q(layouts.RUN_INFO))
        self.pub_warmup = self.create_publisher(String, layouts.WARMUP, q(layouts.WARMUP))
        self.pub_status = self.create_publisher(String, layouts.RUN_STATUS, q(layouts.RUN_STATUS))
        self.pub_trial = self.create_publisher(Float64MultiArray, layouts.TRIAL_STATE, q(layouts.TRIAL_STATE))
        self.pub_state = self.create_publisher(Float64MultiArray, layouts.STATE, q(layouts.STATE))
        self.pub_joint = self.create_publisher(JointState, layouts.JOINT_STATE, q(layouts.JOINT_STATE))
        self.pub_gas = self.create_publisher(FluidPressure, layouts.GAS_PRESSURE, q(layouts.GAS_PRESSURE))

        self.grids = {}
        self.recorder_ready = False
        self.side_error = {}
        for side in SIDES:
            self.create_subscription(Float64MultiArray, layouts.side_topic(side, "reaction"),
                                     lambda m, s=side: self._on_reaction(s, m),
                                     q(layouts.side_topic(side, "reaction")))
            self.create_subscription(String, layouts.side_topic(side, "grid"),
                                     lambda m, s=side: self.grids.__setitem__(s, m.data),
                                     q(layouts.side_topic(side, "grid")))
            self.create_subscription(String, layouts.side_topic(side, "diagnostics"),
                                     lambda m, s=side: self._on_diag(s, m),
                                     q(layouts.side_topic(side, "diagnostics")))
        self.create_subscription(String, layouts.RECORDER_STATUS, self._on_recorder,
                                 q(layouts.RECORDER_STATUS))
        self.bench = []  # (stamp_ns, crank_rad) / pressures matched by stamp
        self._bench_p, self._bench_c = {}, {}
        if self.gas_input == "bench":
            self.create_subscription(FluidPressure, layouts.BENCH_PRESSURE, self._on_bench_p,
                                     q(layouts.BENCH_PRESSURE))
            self.create_subscription(JointState, layouts.BENCH_CRANK, self._on_bench_c, q(layouts.BENCH_CRANK))

        self.pub_info.publish(M.string_msg(self._run_info()))
        self.phase = "gas"
        self.phase_t0 = time.monotonic()
        self.gas = None
        self.stepper = None
        self.wall_t0 = None
        M.wall_timer(self, 0.05, self._tick)

    def _cosim(self):
        import importlib

        return importlib.import_module(self.get_parameter("cosim_module").value)

    # ------------------------------------------------------------------ run info
    def _run_info(self) -> dict:
        flat = to_flat_dict(self.cfg)
        path = self.get_parameter("params_file").value
        text = None
        if path and os.path.isfile(path):
            with open(path, encoding="utf-8") as fh:
                text = fh.read()
        if text is None:
            text = params_yaml_text(flat, {"use_sim_time": True})
        ctx = {}
        cpath = self.get_parameter("run_context_file").value
        if cpath and os.path.isfile(cpath):
            with open(cpath, encoding="utf-8") as fh:
                ctx = json.load(fh)
        solver = {k: getattr(self.cfg.solver, k) for k in self.cfg.solver.__dataclass_fields__}
        return {
            "package": "pistontribo_ros", "package_version": __version__,
            "params_file": path or None, "params_file_text": text, "parameters": flat,
            "solver": solver, "dynamics": {k: getattr(self.cfg.dynamics, k)
                                           for k in self.cfg.dynamics.__dataclass_fields__},
            "window": {"start_deg": self.cfg.simulation.start_deg, "end_deg": self.cfg.simulation.end_deg,
                       "step_deg": self.cfg.simulation.step_deg},
            "gas_input": self.gas_input, "warmup": self.cfg.simulation.warmup,
            "command_line": ctx.get("command_line", sys.argv), "run_context": ctx,
            "host": socket.gethostname(), "rmw": os.environ.get("RMW_IMPLEMENTATION", ""),
            "sim_time_origin_s": layouts.SIM_TIME_ORIGIN_S,
            "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        }

    # ------------------------------------------------------------------ callbacks
    def _on_recorder(self, msg):
        self.recorder_ready = True

    def _on_diag(self, side, msg):
        try:
            d = json.loads(msg.data)
        except ValueError:
            return
        if "error" in d:
            self.side_error[side] = d["error"]

    def _on_bench_p(self, msg):
        self._bench_p[M.ns_from_stamp(msg.header.stamp)] = msg.fluid_pressure
        self._match_bench()

    def _on_bench_c(self, msg):
        if "crank" in msg.name:
            i = list(msg.name).index("crank")
            self._bench_c[M.ns_from_stamp(msg.header.stamp)] = msg.position[i]
            self._match_bench()

    def _match_bench(self):
        for ns in sorted(set(self._bench_p) & set(self._bench_c)):
            self.bench.append((self._bench_c.pop(ns), self._bench_p.pop(ns)))

    # ------------------------------------------------------------------ state machine
    def _tick(self):
        try:
            if self.phase == "gas":
                self._phase_gas()
            elif self.phase == "warmup":
                self._phase_warmup()
            elif self.phase == "peers":
                self._phase_peers()
            elif self.phase == "exchange":
                self._check_exchange()
        except PistonTriboError as exc:
            self._finish(False, str(exc))
        except Exception as exc:  # noqa: BLE001 - never hang on an unexpected error
            self._finish(False, f"{type(exc).__name__}: {exc}")

    def _phase_gas(self):
        if self.gas_input == "model":
            self.gas = None  # the core's source (model or gas.source CSV)
            self._next("warmup")
            return
        trace = self._bench_trace()
        if trace is not None:
            self.gas = trace
            self.get_logger().info(f"gas pressure from the bench topics: {len(self.bench)} samples, "
                                   f"peak {max(p for _c, p in self.bench) / 1e6:.2f} MPa")
            self._next("warmup")
        elif time.monotonic() - self.phase_t0 > float(self.get_parameter("bench_timeout_s").value):
            raise PistonTriboError(
                f"gas_input bench: no full 720 deg cycle on {layouts.BENCH_PRESSURE} + {layouts.BENCH_CRANK} "
                f"after {self.get_parameter('bench_timeout_s').value:.0f} s ({len(self.bench)} samples)")

    def _bench_trace(self):
        """PressureTrace from the last 720 deg of bench samples, or None if not yet a full cycle.

        Samples are paired by header stamp; a cycle counts only if it has no gap wider than
        3x its median sample spacing (a lost sample makes the node wait for the next cycle)."""
        if len(self.bench) < 8:
            return None
        pairs = sorted(self.bench)  # by crank angle (continuous, increasing with time)
        ang = np.degrees(np.unwrap([c for c, _p in pairs]))
        if ang[-1] - ang[0] < 720.0:
            return None
        from ..core.gas import PressureTrace

        sel = ang > ang[-1] - 720.0 + 1e-9
        th = np.mod(ang[sel] + 360.0, 720.0) - 360.0
        p = np.array([pp for _c, pp in pairs])[sel]
        order = np.argsort(th)
        th, p = th[order], p[order]
        keep = np.concatenate([[True], np.diff(th) > 1e-9])
        th, p = th[keep], p[keep]
        gaps = np.diff(np.concatenate([th, [th[0] + 720.0]]))
        if gaps.max() > 3.0 * np.median(gaps):
            j = int(np.argmax(gaps))
            self.get_logger().warning(f"bench cycle has a gap of {gaps[j]:.2f} deg after {th[j]:.2f} deg; "
                                      "waiting for a complete cycle", throttle_duration_sec=5.0)
            return None
        return PressureTrace(th, p, source="bench topics")

    def _phase_warmup(self):
        self.initial = None
        if self.cfg.simulation.warmup and self.cfg.simulation.warmup_max_cycles > 0:
            warm_up = self._cosim().warm_up
            t0 = time.perf_counter()
            self.get_logger().info("periodic warm-up (in-process, coarse mesh "
                                   f"{self.cfg.simulation.warmup_mesh_nx}x{self.cfg.simulation.warmup_mesh_ny})")
            res = warm_up(self.cfg, gas_pressure=self.gas,
                          on_cycle=lambda c, d: self.get_logger().info(f"warm-up cycle {c}: change {d * 1e6:.3f} um"))
            info = res.as_dict()
            info["wall_time_s"] = time.perf_counter() - t0
            self.pub_warmup.publish(M.string_msg(info))
            self.initial = res.state
            self.summary["warmup"] = info
            if not res.converged:
                self.get_logger().warning(f"warm-up did not reach {res.tolerance_m * 1e6:.3f} um in "
                                          f"{res.cycles} cycles (changes {info['changes_m']})")
        else:
            self.pub_warmup.publish(M.string_msg({"converged": False, "cycles": 0, "disabled": True}))
        self._next("peers")

    def _phase_peers(self):
        need_rec = bool(self.get_parameter("wait_for_recorder").value)
        missing = [s for s in SIDES if s not in self.grids]
        subs = self.pub_trial.get_subscription_count()
        ok = not missing and subs >= len(SIDES) + (1 if need_rec else 0) and (self.recorder_ready or not need_rec)
        if ok:
            self._start_window()
            return
        if time.monotonic() - self.phase_t0 > float(self.get_parameter("startup_timeout_s").value):
            what = [f"lubrication node of side {s} (no {layouts.side_topic(s, 'grid')})" for s in missing]
            if need_rec and not self.recorder_ready:
                what.append("recorder_node")
            raise PistonTriboError(f"startup timeout: waiting for {', '.join(what) or 'subscribers'}")

    def _next(self, phase):
        self.phase = phase
        self.phase_t0 = time.monotonic()

    # ------------------------------------------------------------------ exchange
    def _start_window(self):
        self.stepper = self._cosim().CoupledStepper(self.cfg, self.gas, initial=self.initial)
        warn = steady_start_warning(self.cfg)
        if warn:
            self.get_logger().warning(warn)
        self.wall_t0 = time.perf_counter()
        self.trials = 0
        self.min_film = math.inf
        self.max_wall = {s: 0.0 for s in SIDES}
        self.step_walls = []  # wall time of each converged step (s)
        self._t_step = time.perf_counter()
        self.pub_status.publish(M.string_msg({"state": "started", "steps": self.stepper.nsteps}))
        self._publish_converged(self.stepper.converged_record())
        self._next("exchange")
        self._send_trial()

    def _publish_converged(self, rec):
        ns = layouts.sim_time_ns(rec["time_s"])
        stamp = M.stamp_from_ns(ns)
        self.pub_clock.publish(M.clock_msg(ns))
        self.pub_state.publish(M.record_msg(layouts.STATE_FIELDS, rec))
        self.pub_joint.publish(M.joint_state_msg(
            ["e_t", "e_b", "tilt", "crank"],
            [rec["e_t_m"], rec["e_b_m"], rec["tilt_rad"], rec["crank_angle_rad"]],
            [rec["e_t_dot_m_s"], rec["e_b_dot_m_s"], (rec["e_t_dot_m_s"] - rec["e_b_dot_m_s"])
             / self.cfg.piston.length_m, self.cfg.engine.omega_rad_s],
            [rec["reaction_force_N"], rec["reaction_force_N"], rec["reaction_moment_Nm"], 0.0],
            stamp=stamp, frame_id="piston"))
        self.pub_gas.publish(M.fluid_pressure_msg(rec["gas_pressure_Pa"], stamp, "cylinder"))

    def _send_trial(self, resend=False):
        if not resend:
            n, k, st = self.stepper.trial()
            self.current = (n, k)
            self.trial_msg = M.record_msg(layouts.STATE_FIELDS, self.stepper.trial_record(n, k, st))
            self.got = {}
            self.retries = 0
            self.trials += 1
        self.sent_t = time.monotonic()
        self.pub_trial.publish(self.trial_msg)

    def _on_reaction(self, side, msg):
        try:
            rec = M.record_from_msg(msg, layouts.REACTION_FIELDS)
        except ValueError as exc:
            self.get_logger().warning(f"{side}: malformed reaction ignored ({exc})")
            return
        key = (int(rec["step"]), int(rec["iteration"]))
        if self.phase != "exchange":
            return  # the step-0 commit answers and late messages after the end
        if key != self.current:
            if key[0] == 0 or key < self.current:
                if key[0] != 0:
                    self.get_logger().warning(f"stale reaction from {side} (step {key[0]}, iteration "
                                              f"{key[1]}) ignored; waiting for {self.current}")
                return
            self.get_logger().warning(f"unexpected reaction from {side} {key} ignored; waiting for {self.current}")
            return
        if side in self.got:
            self.get_logger().warning(f"duplicate reaction from {side} {key} ignored")
            return
        if int(rec["side_sign"]) != (1 if side == "major" else -1):
            self.get_logger().warning(f"reaction on the {side} topic has side_sign {rec['side_sign']}: ignored")
            return
        self.got[side] = rec
        self.max_wall[side] = max(self.max_wall[side], rec["wall_time_s"])
        if len(self.got) == len(SIDES):
            self._advance()

    def _advance(self):
        sides = [self.got[s] for s in SIDES]
        # same summation order as Reaction.from_sides in the in-process loop (bit-identical)
        reaction = Reaction(force_z_N=float(sum(r["force_z_N"] for r in sides)),
                            moment_Nm=float(sum(r["moment_Nm"] for r in sides)),
                            friction_N=float(sum(r["friction_N"] for r in sides)))
        status = self.stepper.update(reaction)
        if status == "iterate":
            self._send_trial()
            return
        if status == "converged":  # a failed step's last exchange is a trial, not a converged film
            films = [r["min_film_m"] for r in sides if math.isfinite(r["min_film_m"])]
            self.min_film = min([self.min_film, *films])
        rec = self.stepper.converged_record()
        now = time.perf_counter()
        self.step_walls.append(now - self._t_step)
        self._t_step = now
        self._publish_converged(rec)
        if status == "failed":
            self._finish(False, f"step {rec['step']} did not converge (eq. 22) in {rec['iteration']} iterations")
        elif self.stepper.done:
            self._finish(True, "window completed")
        else:
            self._send_trial()

    def _check_exchange(self):
        n, k = self.current
        for side in SIDES:
            if side in self.side_error:
                raise PistonTriboError(f"lubrication node of side {side} reported: {self.side_error[side]}")
        waiting = [s for s in SIDES if s not in self.got]
        now = time.monotonic()
        for side in waiting:
            if self.count_publishers(layouts.side_topic(side, "reaction")) == 0:
                self._gone = getattr(self, "_gone", {})
                t0 = self._gone.setdefault(side, now)
                if now - t0 > float(self.get_parameter("gone_grace_s").value):
                    raise PistonTriboError(
                        f"lubrication node of side {side} is gone (no publisher on "
                        f"{layouts.side_topic(side, 'reaction')}) while waiting for step {n} iteration {k}")
            elif getattr(self, "_gone", {}).pop(side, None) is not None:
                pass
        if not waiting:
            return
        first = self.trials <= 1
        limit = self.first_timeout_s if first else max(self.timeout_s, 10.0 * max(self.max_wall.values()))
        if now - self.sent_t > limit:
            if self.retries >= self.max_retries:
                raise PistonTriboError(
                    f"no reaction from the {' and '.join(waiting)} side for step {n} iteration {k} after "
                    f"{self.retries} resends ({limit:.1f} s timeout each)")
            self.retries += 1
            self.get_logger().warning(f"no reaction from {', '.join(waiting)} for step {n} iteration {k} in "
                                      f"{limit:.1f} s: resending the trial ({self.retries}/{self.max_retries})")
            self._send_trial(resend=True)

    def _finish(self, ok, text):
        if self.done_future.done():
            return
        wall = time.perf_counter() - self.wall_t0 if self.wall_t0 else 0.0
        steps = self.stepper.state.step if self.stepper is not None else 0
        summary = {"state": "finished" if ok else "failed", "reason": text, "steps": steps,
                   "trials": getattr(self, "trials", 0), "wall_time_s": wall,
                   "s_per_step": wall / steps if steps else None,
                   "min_film_m": self.min_film if getattr(self, "min_film", math.inf) < math.inf else None,
                   "step_wall_s": [round(x, 6) for x in getattr(self, "step_walls", [])]}
        self.summary.update(summary)
        self.pub_status.publish(M.string_msg(summary))
        if ok:
            self.get_logger().info(f"{text}: {steps} steps, {summary['trials']} exchanges, {wall:.2f} s")
        else:
            self.get_logger().error(f"run failed: {text}")
            self.exit_code = 1
        self.phase = "done"
        self.done_future.set_result(ok)

    def flush(self, timeout_s=2.0):
        for p in (self.pub_state, self.pub_trial, self.pub_status, self.pub_clock, self.pub_joint, self.pub_gas):
            p.wait_for_all_acked(Duration(seconds=timeout_s))


def main(args=None):
    rclpy.init(args=args)
    node = None
    rc = 0
    try:
        node = DynamicsNode()
        rclpy.spin_until_future_complete(node, node.done_future)
        node.flush()
        rc = node.exit_code
    except (KeyboardInterrupt, ExternalShutdownException):
        rc = 130 if node is None or not node.done_future.done() else node.exit_code
    except PistonTriboError as exc:
        print(f"dynamics_node: error: {exc}", flush=True)
        rc = 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return rc


if __name__ == "__main__":
    raise SystemExit(main())
