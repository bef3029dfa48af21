"""Topic names and the layouts of the Float64MultiArray records of the suite.

Pure Python (no ROS import): the nodes use it to write, the rosbags tools to read.
Every record array carries its field names in ``layout.dim[0].label`` as a comma-separated
list (``size`` = number of fields), so a bag is self-describing; the tuples below are the
authoritative order.  All values are SI (m, s, N, N m, Pa, rad).
"""

from __future__ import annotations

import math

# ----------------------------------------------------------------------------- topics
CLOCK = "/clock"  # rosgraph_msgs/Clock, simulated time
RUN_INFO = "/pistontribo/run_info"  # std_msgs/String, JSON: config text, version, solver settings
WARMUP = "/pistontribo/warmup"  # std_msgs/String, JSON: how the periodic warm-up converged
TRIAL_STATE = "/piston/trial_state"  # Float64MultiArray STATE_FIELDS, one per (step, iteration)
STATE = "/piston/state"  # Float64MultiArray STATE_FIELDS, converged state of each step
JOINT_STATE = "/piston/joint_state"  # sensor_msgs/JointState for Foxglove plots (e_t, e_b, tilt)
GAS_PRESSURE = "/piston/gas_pressure"  # sensor_msgs/FluidPressure used by the dynamics
BENCH_PRESSURE = "/bench/cylinder_pressure"  # sensor_msgs/FluidPressure, Pa (absolute)
BENCH_CRANK = "/bench/crank"  # sensor_msgs/JointState, name ["crank"], position rad, velocity rad/s


def side_topic(side: str, leaf: str) -> str:
    """/lubrication/<side>/<leaf>: reaction, diagnostics, grid, pressure, film, deflection."""
    return f"/lubrication/{side}/{leaf}"


FIELD_LEAVES = ("pressure", "film", "deflection")  # sensor_msgs/Image 32FC1 (or *_f64 arrays)

# ----------------------------------------------------------------------------- records
STATE_FIELDS = (
    "step", "iteration", "time_s", "crank_angle_rad", "x_m", "x_dot_m_s", "x_ddot_m_s2",
    "e_t_m", "e_b_m", "e_t_dot_m_s", "e_b_dot_m_s", "e_t_ddot_m_s2", "e_b_ddot_m_s2",
    "tilt_rad", "gas_pressure_Pa", "gas_force_N", "side_force_N", "conrod_angle_rad",
    "reaction_force_N", "reaction_moment_Nm", "friction_N", "converged",
)

REACTION_FIELDS = (
    "step", "iteration", "time_s", "crank_angle_rad", "side_sign",
    "force_z_N", "moment_Nm", "friction_N", "load_N", "skirt_load_N",
    "min_film_m", "skirt_min_film_m", "oil_ring_min_film_m", "compression_ring_min_film_m",
    "skirt_peak_pressure_Pa", "oil_ring_peak_pressure_Pa", "compression_ring_peak_pressure_Pa",
    "skirt_share_load_N", "oil_ring_load_N", "compression_ring_load_N",
    "oil_ring_offset_m", "compression_ring_offset_m",
    "friction_power_W", "converged", "iterations", "residual", "wall_time_s",
    "asperity_load_N",
)

CONTACTS = ("skirt", "oil_ring", "compression_ring")


def label(fields) -> str:
    return ",".join(fields)


def unpack(fields, data) -> dict:
    """dict of a record array read back (``data`` any sequence of floats)."""
    if len(data) != len(fields):
        raise ValueError(f"record has {len(data)} values, layout expects {len(fields)}")
    return {k: float(v) for k, v in zip(fields, data)}


# ----------------------------------------------------------------------------- catalogue
# Added for the nodes / recorder (pure Python, no ROS import).  ``TOPIC_TYPES`` maps every
# fixed topic of the suite to its ROS type name; ``side_topics`` gives the per-side ones.
RUN_STATUS = "/pistontribo/run_status"  # std_msgs/String JSON: started / finished / failed (+ reason)
RECORDER_STATUS = "/pistontribo/recorder_status"  # std_msgs/String JSON: recorder ready, bag path

SIDE_LEAVES = ("reaction", "diagnostics", "grid") + FIELD_LEAVES + tuple(f"{x}_f64" for x in FIELD_LEAVES)

TOPIC_TYPES = {
    CLOCK: "rosgraph_msgs/msg/Clock",
    RUN_INFO: "std_msgs/msg/String",
    WARMUP: "std_msgs/msg/String",
    RUN_STATUS: "std_msgs/msg/String",
    RECORDER_STATUS: "std_msgs/msg/String",
    TRIAL_STATE: "std_msgs/msg/Float64MultiArray",
    STATE: "std_msgs/msg/Float64MultiArray",
    JOINT_STATE: "sensor_msgs/msg/JointState",
    GAS_PRESSURE: "sensor_msgs/msg/FluidPressure",
    BENCH_PRESSURE: "sensor_msgs/msg/FluidPressure",
    BENCH_CRANK: "sensor_msgs/msg/JointState",
}

_SIDE_LEAF_TYPES = {
    "reaction": "std_msgs/msg/Float64MultiArray",  # REACTION_FIELDS, one per (step, iteration)
    "diagnostics": "std_msgs/msg/String",  # JSON per solve: iterations, residual, wall time
    "grid": "std_msgs/msg/String",  # JSON: axes (m), units, field names, image layout
    "pressure": "sensor_msgs/msg/Image",  # 32FC1, Pa (gauge)
    "film": "sensor_msgs/msg/Image",  # 32FC1, m
    "deflection": "sensor_msgs/msg/Image",  # 32FC1, m
    "pressure_f64": "std_msgs/msg/Float64MultiArray",
    "film_f64": "std_msgs/msg/Float64MultiArray",
    "deflection_f64": "std_msgs/msg/Float64MultiArray",
}

# QoS classes (depths are stated in nodes/_msgs.py): "exchange" reliable/volatile keep-last,
# "latched" reliable/transient-local depth 1, "fields" reliable/volatile keep-last deep,
# "clock" reliable keep-last, "stream" reliable keep-last (bench data, joint state).
TOPIC_QOS = {
    CLOCK: "clock", RUN_INFO: "latched", WARMUP: "latched", RUN_STATUS: "latched",
    RECORDER_STATUS: "latched", TRIAL_STATE: "exchange", STATE: "exchange",
    JOINT_STATE: "stream", GAS_PRESSURE: "stream", BENCH_PRESSURE: "stream", BENCH_CRANK: "stream",
}
_SIDE_LEAF_QOS = {"reaction": "exchange", "diagnostics": "stream", "grid": "latched"}


def side_topics(side: str) -> dict:
    """topic -> ROS type of one side's topics."""
    return {side_topic(side, leaf): _SIDE_LEAF_TYPES[leaf] for leaf in SIDE_LEAVES}


def suite_topics(sides=("major", "minor")) -> dict:
    """Every topic of the suite -> ROS type name (what the recorder subscribes to)."""
    out = dict(TOPIC_TYPES)
    for s in sides:
        out.update(side_topics(s))
    return out


def topic_qos_class(topic: str) -> str:
    if topic in TOPIC_QOS:
        return TOPIC_QOS[topic]
    leaf = topic.rsplit("/", 1)[-1]
    return _SIDE_LEAF_QOS.get(leaf, "fields")


SUITE_PREFIXES = ("/piston/", "/lubrication/", "/bench/", "/pistontribo/")

# ----------------------------------------------------------------------------- sim time
# Simulated ROS time (the /clock the dynamics node publishes, every header stamp and the bag's
# log time) is SIM_TIME_ORIGIN_S + time_s of the core's state.  The origin keeps stamps
# positive when a window starts before firing TDC (negative time_s); it is a constant, so
# time differences are engine time.
SIM_TIME_ORIGIN_S = 1.0


def sim_time_ns(time_s: float) -> int:
    return int(round((SIM_TIME_ORIGIN_S + float(time_s)) * 1e9))


def time_s_from_ns(ns: int) -> float:
    return ns * 1e-9 - SIM_TIME_ORIGIN_S


# ----------------------------------------------------------------------------- exchanges
def exchanges_text(keys, limit: int = 5) -> str:
    """'step 3 exchange 1, step 4 exchange 0' for (step n, exchange k) keys (the first ``limit``,
    then '...'): how the run summary and inspect name the exchanges of a list."""
    keys = list(keys)
    text = ", ".join(f"step {int(n)} exchange {int(k)}" for n, k in keys[:limit])
    return text + (" ..." if len(keys) > limit else "")


def lead_in_text(angles_rad) -> str:
    """'a lead-in of 6 warm-up states (-84.0 to -64.0 deg)': how the lubrication node's log and
    the run summary name step 0's lead-in (angles of its states, increasing)."""
    deg = [math.degrees(float(a)) for a in angles_rad]
    return f"a lead-in of {len(deg)} warm-up states ({deg[0]:.1f} to {deg[-1]:.1f} deg)"
