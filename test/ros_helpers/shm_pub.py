"""Publish N 1800x180 32FC1 images back to back, in bursts of B (argv: N [B]) (test helper)."""
import sys
import time

import numpy as np
import rclpy
from sensor_msgs.msg import Image

from pistontribo_ros.nodes import _msgs as M

n = int(sys.argv[1])
rclpy.init()
node = rclpy.create_node("shm_pub")
pub = node.create_publisher(Image, "/shm_test/image", M.qos("fields"))
t0 = time.time()
while pub.get_subscription_count() < 1 and time.time() - t0 < 20:
    rclpy.spin_once(node, timeout_sec=0.05)
time.sleep(0.5)
burst = int(sys.argv[2]) if len(sys.argv) > 2 else n
arr = np.zeros((1800, 180), np.float32)
for i in range(n):
    arr[0, 0] = i
    pub.publish(M.image_msg(arr, M.stamp_from_ns(i), "major"))
    if (i + 1) % burst == 0:  # a burst never outruns the KEEP_LAST history of the writer
        pub.wait_for_all_acked(rclpy.duration.Duration(seconds=20))
# keep the writer alive until the reader has acknowledged everything
pub.wait_for_all_acked(rclpy.duration.Duration(seconds=20))
time.sleep(1.0)
node.destroy_node()
rclpy.try_shutdown()
