"""Topic names and the layouts of the Float64MultiArray records of the suite.

Pure Python (no ROS import): the nodes use it to write, the rosbags tools to read.
Every record array carries its field names in ``layout.dim[0].label`` as a comma-separated
list (``size`` = number of fields), so a bag is self-describing; the tuples below are the
authoritative order.  All values are SI (m, s, N, N m, Pa, rad).
"""

from __future__ import annotations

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
)

CONTACTS = ("skirt", "oil_ring", "compression_ring")


def label(fields) -> str:
    return ",".join(fields)


def unpack(fields, data) -> dict:
    """dict of a record array read back (``data`` any sequence of floats)."""
    if len(data) != len(fields):
        raise ValueError(f"record has {len(data)} values, layout expects {len(fields)}")
    return {k: float(v) for k, v in zip(fields, data)}
