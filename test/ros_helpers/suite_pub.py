"""Publish a known number of messages on several suite topics (test helper for the recorder).

argv: n [pause_s].  Waits for the recorder's status message, publishes run_info, then n rounds
of (clock, trial record, reaction record, 40x12 pressure image, converged state), paced by
pause_s; prints the per-topic counts as JSON when done (or flushes them as it goes with -v).
"""
import json
import sys
import time

import numpy as np
import rclpy
from rclpy.duration import Duration

from pistontribo_ros import layouts
from pistontribo_ros.nodes import _msgs as M

n = int(sys.argv[1])
pause = float(sys.argv[2]) if len(sys.argv) > 2 else 0.002
rclpy.init()
node = rclpy.create_node("suite_pub")
ready = []
node.create_subscription(M.msg_class("std_msgs/msg/String"), layouts.RECORDER_STATUS,
                         lambda m: ready.append(m.data), M.qos("latched"))
topics = {
    layouts.CLOCK: None, layouts.TRIAL_STATE: None, layouts.STATE: None,
    layouts.side_topic("major", "reaction"): None, layouts.side_topic("major", "pressure"): None,
}
pubs = {t: node.create_publisher(M.msg_class(layouts.suite_topics()[t]), t, M.topic_qos(t)) for t in topics}
info_pub = node.create_publisher(M.msg_class("std_msgs/msg/String"), layouts.RUN_INFO, M.qos("latched"))
t0 = time.time()
while not ready and time.time() - t0 < 30:
    rclpy.spin_once(node, timeout_sec=0.05)
while any(p.get_subscription_count() < 1 for p in pubs.values()) and time.time() - t0 < 30:
    rclpy.spin_once(node, timeout_sec=0.05)
counts = {t: 0 for t in pubs}
# publish some data BEFORE run_info: the recorder must still write run_info first
pubs[layouts.CLOCK].publish(M.clock_msg(layouts.sim_time_ns(0.0)))
counts[layouts.CLOCK] += 1
time.sleep(0.2)
info_pub.publish(M.string_msg({"package_version": "test", "params_file_text": "a: 1",
                               "command_line": ["x"], "solver": {"mesh_nx": 40}}))
counts[layouts.RUN_INFO] = 1
img = np.zeros((40, 12))
for i in range(n):
    ns = layouts.sim_time_ns(i * 1e-5)
    pubs[layouts.CLOCK].publish(M.clock_msg(ns))
    rec = {k: float(i) for k in layouts.STATE_FIELDS}
    pubs[layouts.TRIAL_STATE].publish(M.record_msg(layouts.STATE_FIELDS, rec))
    pubs[layouts.side_topic("major", "reaction")].publish(
        M.record_msg(layouts.REACTION_FIELDS, {k: float(i) for k in layouts.REACTION_FIELDS}))
    img[0, 0] = i
    pubs[layouts.side_topic("major", "pressure")].publish(M.image_msg(img, M.stamp_from_ns(ns), "major"))
    pubs[layouts.STATE].publish(M.record_msg(layouts.STATE_FIELDS, rec))
    for t in (layouts.CLOCK, layouts.TRIAL_STATE, layouts.STATE, layouts.side_topic("major", "reaction"),
              layouts.side_topic("major", "pressure")):
        counts[t] += 1
    if "-v" in sys.argv:
        print(json.dumps(counts), flush=True)
    time.sleep(pause)
for p in pubs.values():
    p.wait_for_all_acked(Duration(seconds=10))
print(json.dumps(counts), flush=True)
node.destroy_node()
rclpy.try_shutdown()
