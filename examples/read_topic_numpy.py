#!/usr/bin/env python3
"""Read one record topic of a pistontribo bag into numpy arrays (rosbags only, no ROS install).

    .venv/bin/python examples/read_topic_numpy.py BAG [TOPIC]

TOPIC defaults to /piston/state (one converged piston state per crank step).  Every record
topic is a std_msgs/Float64MultiArray whose field names are in layout.dim[0].label, so the
bag describes itself; pistontribo_ros/layouts.py has the same lists (STATE_FIELDS,
REACTION_FIELDS).  All values are SI (m, s, N, N m, Pa, rad).

Adapt: change TOPIC, or keep only the highest iteration of each step for a reaction topic
(that is the converged one): see ``converged_only`` below.
"""

import sys
from pathlib import Path

import numpy as np
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore


def read_records(bag, topic):
    """{field name: 1-D numpy array} of every message on ``topic``."""
    columns = None
    # AnyReader reads a complete rosbag2 directory (metadata.yaml + .mcap).  For a bag cut off
    # by a crash use pistontribo_ros.tools.bagio.iter_messages(bag, topics=[topic]) instead.
    with AnyReader([Path(bag)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        if not conns:
            raise SystemExit(f"{bag}: no topic {topic}; topics: {sorted(reader.topics)}")
        for conn, _timestamp_ns, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            names = msg.layout.dim[0].label.split(",")  # the record's field names
            if columns is None:
                columns = {name: [] for name in names}
            for name, value in zip(names, msg.data):
                columns[name].append(value)
    return {name: np.asarray(values) for name, values in columns.items()}


def converged_only(rec):
    """Keep, for each step, the record with the highest iteration (the converged one)."""
    order = np.lexsort((rec["iteration"], rec["step"]))
    steps = rec["step"][order]
    last = np.r_[steps[1:] != steps[:-1], True]  # last row of each step after sorting
    return {k: v[order][last] for k, v in rec.items()}


if __name__ == "__main__":
    bag = sys.argv[1]
    topic = sys.argv[2] if len(sys.argv) > 2 else "/piston/state"
    rec = read_records(bag, topic)
    if topic.endswith("/reaction") or topic.endswith("/trial_state"):
        rec = converged_only(rec)
    print(f"{topic}: {len(rec['step'])} records, fields: {', '.join(rec)}")
    if "e_t_m" in rec:
        theta_deg = np.degrees(rec["crank_angle_rad"])
        i = int(np.argmax(np.abs(rec["e_t_m"])))
        print(f"largest |e_t| = {rec['e_t_m'][i] * 1e6:.2f} um at {theta_deg[i]:.1f} deg")
    if "min_film_m" in rec:
        i = int(np.argmin(rec["min_film_m"]))
        print(f"smallest film = {rec['min_film_m'][i] * 1e6:.3f} um at "
              f"{np.degrees(rec['crank_angle_rad'][i]):.1f} deg")
