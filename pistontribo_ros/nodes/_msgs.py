"""numpy <-> ROS message conversions and the QoS profiles of the suite (thin, no physics).

Arrays are filled with ``bytes`` / ``array.array`` (never element-wise: an 1800 x 180 field
costs 0.15 ms this way against 20-40 ms element by element, see shared/references.md).

* Records (``layouts.STATE_FIELDS`` / ``REACTION_FIELDS``): ``std_msgs/Float64MultiArray``,
  ``layout.dim[0].label`` = comma-separated field names, ``size`` = ``stride`` = field count.
* Fields: ``sensor_msgs/Image`` ``32FC1``, little endian, ``height`` = nx (axial rows, row 0
  at the skirt bottom), ``width`` = ny (circumferential columns), one pixel per node; full
  precision as ``Float64MultiArray`` with dims ``x`` (nx), ``y`` (ny) and a size-1 third
  dimension whose label carries ``step=N;time_s=T`` (the array type has no header).
"""

from __future__ import annotations

import array
import json

import numpy as np
from builtin_interfaces.msg import Time
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, Image, JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, String

from .. import layouts

# ----------------------------------------------------------------------------- QoS
EXCHANGE_DEPTH = 50  # trial states / reactions / converged states: one in flight, margin for resends
FIELDS_DEPTH = 100  # field images: a recorder that lags a few steps loses nothing
STREAM_DEPTH = 1000  # bench samples (500 Hz replay), joint state, diagnostics
CLOCK_DEPTH = 10


def qos(kind: str) -> QoSProfile:
    """QoS profile of a class of ``layouts.topic_qos_class``; every profile is reliable."""
    if kind == "latched":
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)
    depth = {"exchange": EXCHANGE_DEPTH, "fields": FIELDS_DEPTH, "stream": STREAM_DEPTH,
             "clock": CLOCK_DEPTH}[kind]
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def topic_qos(topic: str) -> QoSProfile:
    return qos(layouts.topic_qos_class(topic))


# ----------------------------------------------------------------------------- time
def stamp_from_ns(ns: int) -> Time:
    ns = int(ns)
    if ns < 0:
        raise ValueError(f"negative ROS time {ns} ns")
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def stamp_from_time_s(time_s: float) -> Time:
    """Header stamp of a core time (s): SIM_TIME_ORIGIN_S + time_s."""
    return stamp_from_ns(layouts.sim_time_ns(time_s))


def ns_from_stamp(stamp) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def clock_msg(ns: int) -> Clock:
    return Clock(clock=stamp_from_ns(ns))


# ----------------------------------------------------------------------------- records
def record_msg(fields, values) -> Float64MultiArray:
    """Record message from a dict (every field required) or a sequence in ``fields`` order."""
    if isinstance(values, dict):
        missing = [k for k in fields if k not in values]
        if missing:
            raise KeyError(f"record is missing fields {missing}")
        seq = [float(values[k]) for k in fields]
    else:
        seq = [float(v) for v in values]
        if len(seq) != len(fields):
            raise ValueError(f"record has {len(seq)} values, layout expects {len(fields)}")
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=layouts.label(fields), size=len(fields),
                                          stride=len(fields))]
    msg.data = array.array("d", seq)
    return msg


def record_from_msg(msg, fields=None) -> dict:
    """dict of a record message; with ``fields`` the label must match exactly."""
    if not msg.layout.dim:
        raise ValueError("record message has no layout")
    names = tuple(msg.layout.dim[0].label.split(","))
    if fields is not None and names != tuple(fields):
        raise ValueError(f"record layout {msg.layout.dim[0].label!r} does not match the expected fields")
    return layouts.unpack(names, msg.data)


# ----------------------------------------------------------------------------- fields
def image_msg(arr, stamp: Time, frame_id: str) -> Image:
    """2-D array (nx, ny) -> Image 32FC1 (height nx, width ny)."""
    a = np.ascontiguousarray(arr, dtype="<f4")
    if a.ndim != 2:
        raise ValueError(f"field must be 2-D, got shape {a.shape}")
    msg = Image()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.height, msg.width = int(a.shape[0]), int(a.shape[1])
    msg.encoding = "32FC1"
    msg.is_bigendian = 0
    msg.step = 4 * msg.width
    msg.data = a.tobytes()
    return msg


def image_to_array(msg) -> np.ndarray:
    if msg.encoding not in ("32FC1", "64FC1"):
        raise ValueError(f"unsupported encoding {msg.encoding!r}")
    dt = np.dtype("f4" if msg.encoding == "32FC1" else "f8").newbyteorder(">" if msg.is_bigendian else "<")
    row = np.dtype(dt).itemsize * msg.width
    buf = np.frombuffer(bytes(msg.data), dtype=np.uint8).reshape(msg.height, msg.step)[:, :row]
    return np.ascontiguousarray(buf).view(dt).reshape(msg.height, msg.width).astype(np.float64)


def f64_field_msg(arr, step: int, time_s: float) -> Float64MultiArray:
    """2-D array -> full-precision Float64MultiArray (dims x, y and a step/time tag)."""
    a = np.ascontiguousarray(arr, dtype="<f8")
    if a.ndim != 2:
        raise ValueError(f"field must be 2-D, got shape {a.shape}")
    nx, ny = a.shape
    msg = Float64MultiArray()
    msg.layout.dim = [
        MultiArrayDimension(label="x", size=nx, stride=nx * ny),
        MultiArrayDimension(label="y", size=ny, stride=ny),
        MultiArrayDimension(label=f"step={int(step)};time_s={float(time_s)!r}", size=1, stride=1),
    ]
    msg.data = array.array("d", a.tobytes())
    return msg


def f64_field_from_msg(msg):
    """(array (nx, ny), step, time_s) of a full-precision field message."""
    d = msg.layout.dim
    nx, ny = int(d[0].size), int(d[1].size)
    tags = dict(kv.split("=", 1) for kv in d[2].label.split(";")) if len(d) > 2 else {}
    if isinstance(msg.data, array.array):
        a = np.frombuffer(msg.data, dtype=np.float64)
    else:
        a = np.asarray(msg.data, dtype=np.float64)
    return (a.reshape(nx, ny).copy(), int(tags.get("step", -1)), float(tags.get("time_s", "nan")))


# ----------------------------------------------------------------------------- misc
def string_msg(obj) -> String:
    return String(data=obj if isinstance(obj, str) else json.dumps(obj, sort_keys=True, default=float))


def fluid_pressure_msg(p_pa: float, stamp: Time, frame_id: str = "cylinder", variance: float = 0.0) -> FluidPressure:
    msg = FluidPressure()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.fluid_pressure = float(p_pa)
    msg.variance = float(variance)
    return msg


def joint_state_msg(names, positions, velocities=(), efforts=(), stamp: Time | None = None,
                    frame_id: str = "") -> JointState:
    msg = JointState()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.name = list(names)
    msg.position = array.array("d", [float(v) for v in positions])
    msg.velocity = array.array("d", [float(v) for v in velocities])
    msg.effort = array.array("d", [float(v) for v in efforts])
    return msg


def msg_class(type_name: str):
    """Python class of a ROS type name such as ``sensor_msgs/msg/Image``."""
    import importlib

    pkg, kind, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.{kind}"), name)


def wall_timer(node, period_s: float, callback):
    """Timer on the steady (wall) clock: with use_sim_time the node clock only moves with /clock,
    and the suite's timeouts, flushes and discovery must run in wall time."""
    from rclpy.clock import Clock, ClockType

    return node.create_timer(float(period_s), callback, clock=Clock(clock_type=ClockType.STEADY_TIME))
