"""Count images received until idle (test helper); prints the count."""
import sys
import time

import rclpy
from sensor_msgs.msg import Image

from pistontribo_ros.nodes import _msgs as M

n = int(sys.argv[1])
rclpy.init()
node = rclpy.create_node("shm_sub")
got = []
node.create_subscription(Image, "/shm_test/image", lambda m: got.append(m.header.stamp.nanosec), M.qos("fields"))
t_last = time.time() + 30
while time.time() < t_last and len(got) < n:
    before = len(got)
    rclpy.spin_once(node, timeout_sec=0.1)
    if len(got) != before:
        t_last = time.time() + 5
print(len(got), len(set(got)), flush=True)
node.destroy_node()
rclpy.try_shutdown()
