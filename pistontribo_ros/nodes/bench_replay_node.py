"""bench_replay_node: replays test-bench data as a live bench would publish it.

Publishes, for each sample of the recorded cycle,
  ``/bench/cylinder_pressure``  sensor_msgs/FluidPressure, absolute pressure in Pa, frame ``cylinder``
  ``/bench/crank``              sensor_msgs/JointState, name ["crank"], position = crank angle in rad
                                (0 at firing TDC, increasing, continuous over cycles), velocity rad/s
both with the same header stamp = the simulated time of that crank angle
(SIM_TIME_ORIGIN_S + (angle - simulation.start_deg) / omega), paced at ``rate_hz`` wall time,
starting at the window start angle, for ``cycles`` cycles (then it idles until the run ends).

Sources (``source`` parameter): a CSV export (``#`` comment lines, then the header
``crank_angle_deg,pressure_Pa``; any 720-deg cycle, read by ``core.gas.PressureTrace``), or
an MCAP bag / rosbag2 directory holding those two topics (paired by stamp; the last 720 deg).
"""

from __future__ import annotations

import json
import math
import os

import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.task import Future
from sensor_msgs.msg import FluidPressure, JointState
from std_msgs.msg import String

from .. import layouts
from ..core.errors import PistonTriboError, TraceError
from . import _msgs as M
from ._common import config_from_node, declare_core_params


def load_bench_cycle(source: str):
    """(crank angles in deg sorted in [-360, 360), pressures in Pa) of one cycle from CSV or bag."""
    if not source:
        raise TraceError("source: give a CSV file (crank_angle_deg,pressure_Pa) or an MCAP bag")
    if source.endswith(".csv"):
        from ..core.gas import PressureTrace

        tr = PressureTrace.from_csv(source)
        return np.asarray(tr._th, float), np.asarray(tr._p, float)
    if not os.path.exists(source):
        raise TraceError(f"source: {source} not found")
    from ..tools.bagio import iter_messages

    pres, crank = {}, {}
    for topic, _t, _ts, msg in iter_messages(source, topics=[layouts.BENCH_PRESSURE, layouts.BENCH_CRANK]):
        ns = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
        if topic == layouts.BENCH_PRESSURE:
            pres[ns] = float(msg.fluid_pressure)
        elif "crank" in list(msg.name):
            crank[ns] = float(msg.position[list(msg.name).index("crank")])
    keys = sorted(set(pres) & set(crank))
    if len(keys) < 8:
        raise TraceError(f"{source}: fewer than 8 stamp-matched samples on {layouts.BENCH_PRESSURE} "
                         f"and {layouts.BENCH_CRANK}")
    ang = np.degrees(np.unwrap([crank[k] for k in keys]))
    p = np.array([pres[k] for k in keys])
    if ang[-1] - ang[0] < 700.0:
        raise TraceError(f"{source}: bench data span {ang[-1] - ang[0]:.1f} deg, need one 720 deg cycle")
    sel = ang > ang[-1] - 720.0 + 1e-9
    th = np.mod(ang[sel] + 360.0, 720.0) - 360.0
    order = np.argsort(th)
    return th[order], p[sel][order]


class BenchReplayNode(Node):
    def __init__(self):
        super().__init__("bench_replay_node")
        declare_core_params(self)
        self.declare_parameter("source", "")
        self.declare_parameter("rate_hz", 500.0)
        self.declare_parameter("cycles", 3)
        self.declare_parameter("min_subscribers", 1)  # start once this many readers matched
        self.declare_parameter("frame_id", "cylinder")
        self.declare_parameter("exit_on_finish", True)
        self.cfg = config_from_node(self)
        th, p = load_bench_cycle(self.get_parameter("source").value)
        start = self.cfg.simulation.start_deg
        # one cycle of samples, in crank order from the window start angle
        rel = np.mod(th - start, 720.0)
        order = np.argsort(rel)
        self.rel_deg, self.p = rel[order], p[order]
        self.omega = self.cfg.engine.omega_rad_s
        self.start_deg = start
        self.frame = self.get_parameter("frame_id").value
        self.cycles = int(self.get_parameter("cycles").value)
        self.i = 0
        self.done_future = Future()
        self.pub_p = self.create_publisher(FluidPressure, layouts.BENCH_PRESSURE, M.topic_qos(layouts.BENCH_PRESSURE))
        self.pub_c = self.create_publisher(JointState, layouts.BENCH_CRANK, M.topic_qos(layouts.BENCH_CRANK))
        self.create_subscription(String, layouts.RUN_STATUS, self._on_status, M.topic_qos(layouts.RUN_STATUS))
        rate = float(self.get_parameter("rate_hz").value)
        self.batch = max(1, int(round(rate / 100.0)))  # 100 timer ticks per second
        self.timer = M.wall_timer(self, self.batch / rate, self._tick)
        self.get_logger().info(f"replaying {len(self.p)} samples/cycle from {self.get_parameter('source').value}, "
                               f"peak {self.p.max() / 1e6:.2f} MPa, {self.cycles} cycles at {rate:.0f} Hz")

    def _tick(self):
        n = len(self.p)
        if self.cycles > 0 and self.i >= self.cycles * n:
            return
        need = int(self.get_parameter("min_subscribers").value)
        if self.i == 0 and min(self.pub_p.get_subscription_count(), self.pub_c.get_subscription_count()) < need:
            return  # not everybody listens yet: keep the first cycle for the consumers
        for _ in range(self.batch):
            if self.cycles > 0 and self.i >= self.cycles * n:
                break
            cyc, j = divmod(self.i, n)
            ang_deg = self.start_deg + self.rel_deg[j] + 720.0 * cyc
            t_s = math.radians(ang_deg - self.start_deg) / self.omega
            stamp = M.stamp_from_time_s(t_s)
            self.pub_c.publish(M.joint_state_msg(["crank"], [math.radians(ang_deg)], [self.omega], stamp=stamp,
                                                 frame_id="crankshaft"))
            self.pub_p.publish(M.fluid_pressure_msg(self.p[j], stamp, self.frame))
            self.i += 1

    def _on_status(self, msg):
        try:
            st = json.loads(msg.data).get("state")
        except ValueError:
            return
        if st in ("finished", "failed") and self.get_parameter("exit_on_finish").value:
            if not self.done_future.done():
                self.done_future.set_result(st)


def main(args=None):
    rclpy.init(args=args)
    node = None
    rc = 0
    try:
        node = BenchReplayNode()
        rclpy.spin_until_future_complete(node, node.done_future)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except PistonTriboError as exc:
        print(f"bench_replay_node: error: {exc}", flush=True)
        rc = 2
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return rc


if __name__ == "__main__":
    raise SystemExit(main())
