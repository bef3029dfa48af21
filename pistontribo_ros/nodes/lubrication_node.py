"""lubrication_node (parameter ``side: major|minor``): one thrust side's films, over DDS.

Thin wrapper of ``core.cosim.SideSolver`` (physics in core/):

* ``/piston/trial_state`` (step n, iteration k)  -> solve -> ``/lubrication/<side>/reaction``
  (REACTION_FIELDS, same (n, k)) and ``/lubrication/<side>/diagnostics`` (JSON: iterations,
  residual, wall time);
* ``/pistontribo/warmup`` (the dynamics node's warm-up report, transient local): its ``lead_in``
  states (the warm-up's last steps before the window start) are solved on this side's mesh
  before step 0, as step 0's film history (``SideSolver.commit(0, state, lead_in)``); the
  converged state of step 0 waits for that report;
* ``/piston/state`` (converged step n) -> ``commit(n)`` (the squeeze term's film history), then
  the fields of that step as ``sensor_msgs/Image`` 32FC1 on ``/lubrication/<side>/pressure``,
  ``film``, ``deflection`` (stamp = simulated time of step n, frame_id = side), optionally
  decimated in time (``field_every_n_steps``) and space (``field_stride``), and in full
  precision (``full_precision``: ``*_f64`` Float64MultiArray topics);
* ``/lubrication/<side>/grid`` (transient local, JSON): axes in m, units, field names, image
  layout, decimation, mesh, solver settings.  It doubles as the "side ready" signal the
  dynamics node waits for.

Protocol checks: a trial already answered (a resend) is answered again from the cache and
logged; a stale trial (older step, or older iteration of the current step) is ignored with a
warning; a trial of step n+1 that overtakes the converged state of step n (two topics, no
ordering between them) is held until that state arrives.

Shutdown: Ctrl-C / SIGTERM during a solve stops it within one Newton iteration (the solver
polls the context); the unfinished solve publishes nothing and the node exits.
"""

from __future__ import annotations

import json
import sys
import time

import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.task import Future
from sensor_msgs.msg import Image
from std_msgs.msg import Float64MultiArray, String

from .. import __version__, layouts
from ..core.alloc import keep_freed_arrays
from ..core.errors import PistonTriboError, SolveInterrupted
from . import _msgs as M
from ._common import config_from_node, declare_core_params


class LubricationNode(Node):
    def __init__(self):
        super().__init__("lubrication_node")
        declare_core_params(self)
        self.declare_parameter("side", "")
        self.declare_parameter("field_every_n_steps", 1)
        self.declare_parameter("field_stride", 1)
        self.declare_parameter("full_precision", False)
        self.declare_parameter("publish_fields", True)
        self.declare_parameter("wait_for_recorder", False)
        self.declare_parameter("exit_on_finish", True)
        # module providing SideSolver / state_from_record (the core's; tests substitute a stand-in)
        self.declare_parameter("cosim_module", "pistontribo_ros.core.cosim")

        side = self.get_parameter("side").value
        if side not in ("major", "minor"):
            raise PistonTriboError(f"side: must be 'major' or 'minor', got {side!r}")
        self.side = side
        self.cfg = config_from_node(self)
        self.every = max(1, int(self.get_parameter("field_every_n_steps").value))
        self.stride = max(1, int(self.get_parameter("field_stride").value))
        self.full = bool(self.get_parameter("full_precision").value)
        self.publish_fields = bool(self.get_parameter("publish_fields").value)
        self.done_future = Future()
        self.exit_code = 0

        import importlib

        cosim = importlib.import_module(self.get_parameter("cosim_module").value)
        SideSolver = cosim.SideSolver
        self._state_from_record = cosim.state_from_record
        self._lead_in_from_dict = cosim.lead_in_from_dict
        mesh = (self.cfg.solver.mesh_nx, self.cfg.solver.mesh_ny)
        t0 = time.perf_counter()
        # a solve polls the context between Newton iterations: rclpy's SIGINT/SIGTERM handler
        # only shuts the context down, and a callback busy in a minutes-long solve would
        # otherwise keep the node alive until the solve ends
        self.solver = SideSolver(self.cfg, side, mesh, should_stop=lambda: not self.context.ok())
        self.get_logger().info(f"{side} side: mesh {mesh[0]}x{mesh[1]} ready in {time.perf_counter() - t0:.2f} s")

        t = lambda leaf: layouts.side_topic(side, leaf)  # noqa: E731
        self.pub_reaction = self.create_publisher(Float64MultiArray, t("reaction"), M.topic_qos(t("reaction")))
        self.pub_diag = self.create_publisher(String, t("diagnostics"), M.topic_qos(t("diagnostics")))
        self.pub_grid = self.create_publisher(String, t("grid"), M.topic_qos(t("grid")))
        self.pub_fields = {leaf: self.create_publisher(Image, t(leaf), M.topic_qos(t(leaf)))
                           for leaf in layouts.FIELD_LEAVES}
        self.pub_f64 = {}
        if self.full:
            self.pub_f64 = {leaf: self.create_publisher(Float64MultiArray, t(leaf + "_f64"),
                                                        M.topic_qos(t(leaf + "_f64")))
                            for leaf in layouts.FIELD_LEAVES}

        self.committed_step = -1
        self.last_key = None  # (n, k) of the last solve
        self.cache = {}  # (n, k) -> reaction message (answers resends)
        self.pending = None  # trial record waiting for the commit of its previous step
        self.lead_in = None  # step 0's lead-in states, once the warm-up report has arrived
        self.pending_state = None  # step 0's converged state waiting for the warm-up report
        self.create_subscription(Float64MultiArray, layouts.TRIAL_STATE, self._on_trial,
                                 M.topic_qos(layouts.TRIAL_STATE))
        self.create_subscription(Float64MultiArray, layouts.STATE, self._on_state, M.topic_qos(layouts.STATE))
        self.create_subscription(String, layouts.RUN_STATUS, self._on_status, M.topic_qos(layouts.RUN_STATUS))
        self.create_subscription(String, layouts.WARMUP, self._on_warmup, M.topic_qos(layouts.WARMUP))

        if self.get_parameter("wait_for_recorder").value:
            self._wait_for_subscribers()
        self.pub_grid.publish(M.string_msg(self._grid_info()))

    # ------------------------------------------------------------------ start-up
    def _wait_for_subscribers(self, timeout_s=30.0):
        """Announce readiness only once the field topics are matched (the recorder sees step 0)."""
        pubs = [self.pub_reaction, self.pub_diag, *self.pub_fields.values(), *self.pub_f64.values()]
        t_end = time.monotonic() + timeout_s
        while time.monotonic() < t_end and any(p.get_subscription_count() < 1 for p in pubs):
            time.sleep(0.05)
        if any(p.get_subscription_count() < 1 for p in pubs):
            self.get_logger().warning("recorder not matched on every field topic after "
                                      f"{timeout_s:.0f} s; starting anyway")

    def _grid_info(self) -> dict:
        g = dict(self.solver.grid)
        s = self.stride
        nx, ny = g["nx"], g["ny"]
        return {
            "side": self.side, "frame_id": self.side, "grid": g,
            "image": {"encoding": "32FC1", "height": len(range(0, nx, s)), "width": len(range(0, ny, s)),
                      "rows": g.get("rows", "axial x"), "cols": g.get("cols", "circumferential y"),
                      "row_spacing_m": g["dx_m"] * s, "col_spacing_m": g["dy_m"] * s,
                      "x0_m": g["x0_m"], "y0_m": g["y0_m"]},
            "fields": {leaf: {"topic": layouts.side_topic(self.side, leaf),
                              "unit": g.get("fields", {}).get(leaf, "")} for leaf in layouts.FIELD_LEAVES},
            "full_precision_topics": [layouts.side_topic(self.side, f + "_f64") for f in layouts.FIELD_LEAVES]
            if self.full else [],
            "decimation": {"every_n_steps": self.every, "stride": s},
            "solver": {k: getattr(self.cfg.solver, k) for k in self.cfg.solver.__dataclass_fields__},
            "package_version": __version__,
        }

    # ------------------------------------------------------------------ protocol
    def _on_status(self, msg):
        try:
            st = json.loads(msg.data).get("state")
        except ValueError:
            return
        if st in ("finished", "failed") and self.get_parameter("exit_on_finish").value:
            self.get_logger().info(f"run {st}: {self.side} side exits")
            if not self.done_future.done():
                self.done_future.set_result(st)

    def _on_trial(self, msg):
        rec = M.record_from_msg(msg, layouts.STATE_FIELDS)
        n, k = int(rec["step"]), int(rec["iteration"])
        if (n, k) in self.cache:
            self.get_logger().warning(f"duplicate trial (step {n}, iteration {k}): answering it again")
            self.pub_reaction.publish(self.cache[(n, k)])
            return
        if n <= self.committed_step or (self.last_key is not None and n == self.last_key[0]
                                        and k < self.last_key[1]):
            self.get_logger().warning(f"stale trial (step {n}, iteration {k}) ignored "
                                      f"(committed step {self.committed_step}, last {self.last_key})")
            return
        if n > self.committed_step + 1:
            self.pending = msg  # its previous step's converged state has not arrived yet
            return
        self._solve(n, k, rec)

    def _solve(self, n, k, rec):
        try:
            out = self.solver.solve(n, k, self._state_from_record(rec))
        except SolveInterrupted:
            self._interrupted(f"solve of step {n} iteration {k}")
            return
        except Exception as exc:  # noqa: BLE001 - report, then stop: the dynamics names the side
            self._fail(f"solve of step {n} iteration {k} failed: {exc}")
            return
        self.last_key = (n, k)
        self._answer(n, k, out)

    def _answer(self, n, k, out):
        rmsg = M.record_msg(layouts.REACTION_FIELDS, out.record)
        self.cache = {key: v for key, v in self.cache.items() if key[0] >= n}
        self.cache[(n, k)] = rmsg
        self.pub_reaction.publish(rmsg)
        r = out.record
        self.pub_diag.publish(M.string_msg({
            "side": self.side, "step": n, "iteration": k, "solver_iterations": int(r["iterations"]),
            "residual": r["residual"], "wall_time_s": r["wall_time_s"], "converged": bool(r["converged"]),
            "min_film_m": r["min_film_m"], "load_N": r["load_N"]}))

    def _on_warmup(self, msg):
        if self.lead_in is not None:
            return
        try:
            info = json.loads(msg.data)
            self.lead_in = self._lead_in_from_dict(info)
        except (ValueError, PistonTriboError) as exc:
            self._fail(f"warm-up report ({layouts.WARMUP}): {exc}")
            return
        if self.pending_state is not None:
            pend, self.pending_state = self.pending_state, None
            self._on_state(pend)

    def _on_state(self, msg):
        rec = M.record_from_msg(msg, layouts.STATE_FIELDS)
        n = int(rec["step"])
        if n <= self.committed_step:
            self.get_logger().warning(f"duplicate/stale converged state of step {n} ignored")
            return
        if n == 0 and self.lead_in is None:
            # the dynamics node publishes its warm-up report before the window starts, but two
            # topics keep no order between them: step 0 waits for the report's lead-in
            self.pending_state = msg
            self.get_logger().info(f"{self.side} side: step 0 arrived before the warm-up report ({layouts.WARMUP}, "
                                   f"its lead-in): waiting for it")
            return
        try:
            if n == 0 or self.last_key is None or self.last_key[0] != n:
                if n != 0:
                    self.get_logger().warning(f"converged state of step {n} without a solve of it: solving it")
                t0 = time.perf_counter()
                out = self.solver.commit(n, self._state_from_record(rec), lead_in=self.lead_in if n == 0 else ())
                if n == 0 and self.lead_in:
                    lo = self.solver.lead_in_outcomes
                    ok = sum(bool(o.record["converged"]) for o in lo)
                    text = layouts.lead_in_text([s.crank_angle_rad for s in self.lead_in])
                    self.get_logger().info(f"{self.side} side: step 0 after {text}, {ok} of {len(lo)} converged, "
                                           f"in {time.perf_counter() - t0:.1f} s")
                self._answer(n, int(rec["iteration"]), out)
            else:
                out = self.solver.commit(n)
        except SolveInterrupted:
            self._interrupted(f"solve of step {n}")
            return
        except Exception as exc:  # noqa: BLE001
            self._fail(f"commit of step {n} failed: {exc}")
            return
        self.committed_step = n
        if self.publish_fields and n % self.every == 0:
            self._publish_fields(out, rec)
        if self.pending is not None:
            pend, self.pending = self.pending, None
            self._on_trial(pend)

    def _publish_fields(self, out, rec):
        stamp = M.stamp_from_time_s(rec["time_s"])
        s = self.stride
        for leaf in layouts.FIELD_LEAVES:
            arr = out.fields[leaf]
            if s > 1:
                arr = arr[::s, ::s]
            self.pub_fields[leaf].publish(M.image_msg(arr, stamp, self.side))
            if self.full:
                self.pub_f64[leaf].publish(M.f64_field_msg(arr, out.step, rec["time_s"]))

    def _interrupted(self, what):
        """Shutdown requested (Ctrl-C / SIGTERM) while solving: nothing is published for it."""
        text = f"{self.side} side: shutdown requested: {what} stopped"
        if self.context.ok():
            self.get_logger().info(text)
        else:
            # the signal shut the context down with the node's /rosout publisher: rclpy's logger
            # would add 'Failed to publish log message to rosout'; the console line alone, in
            # rcutils' default format
            print(f"[INFO] [{time.time():.9f}] [{self.get_logger().name}]: {text}", file=sys.stderr, flush=True)
        if not self.done_future.done():
            self.done_future.set_result("interrupted")

    def _fail(self, text):
        self.get_logger().error(f"{self.side} side: {text}")
        self.pub_diag.publish(M.string_msg({"side": self.side, "error": text}))
        self.pub_diag.wait_for_all_acked(Duration(seconds=2))
        self.exit_code = 1
        if not self.done_future.done():
            self.done_future.set_result("error")

    def flush(self, timeout_s=2.0):
        for p in [self.pub_reaction, self.pub_diag, *self.pub_fields.values(), *self.pub_f64.values()]:
            p.wait_for_all_acked(Duration(seconds=timeout_s))


def main(args=None):
    keep_freed_arrays()  # (the side solves' field-sized arrays reused without page faults)
    rclpy.init(args=args)
    node = None
    rc = 0
    try:
        node = LubricationNode()
        rclpy.spin_until_future_complete(node, node.done_future)
        if node.context.ok():  # after SIGINT/SIGTERM the context is shut down: nothing to flush
            node.flush()
        rc = node.exit_code
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except PistonTriboError as exc:
        print(f"lubrication_node: error: {exc}", flush=True)
        rc = 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return rc


if __name__ == "__main__":
    raise SystemExit(main())
