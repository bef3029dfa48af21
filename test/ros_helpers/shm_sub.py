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
# the fields' QoS with a reader history that holds all n: this Python reader takes one message
# per spin and may lag the writer by more than the product's depth (the product's recorder takes
# raw CDR, 6 field messages per side and step)
qos = M.qos("fields")
qos.depth = max(qos.depth, n)
node.create_subscription(Image, "/shm_test/image", lambda m: got.append(m.header.stamp.nanosec), qos)
t_last = time.time() + 30
while time.time() < t_last and len(got) < n:
    before = len(got)
    rclpy.spin_once(node, timeout_sec=0.1)
    if len(got) != before:
        t_last = time.time() + 5
print(len(got), len(set(got)), flush=True)
node.destroy_node()
rclpy.try_shutdown()
