"""Publishes 640x480 rgb8 images (with matching poses) at a fixed rate for the bag benchmark."""

import array
import sys
import time

import numpy as np
import rclpy
from geometry_msgs.msg import PoseStamped
from sensor_msgs.msg import Image

from fd_active_recog.ros.qos import COMMAND, SENSOR

rate, seconds = float(sys.argv[1]), float(sys.argv[2])
qos = COMMAND if "--reliable" in sys.argv else SENSOR
rclpy.init()
node = rclpy.create_node("bench_image_publisher")
pub = node.create_publisher(Image, "camera/image_raw", qos)
pose_pub = node.create_publisher(PoseStamped, "camera/pose", qos)
pixels = np.random.default_rng(0).integers(0, 255, (480, 640, 3), dtype=np.uint8)
data = array.array("B", pixels.tobytes())
time.sleep(float(sys.argv[3]) if len(sys.argv) > 3 and sys.argv[3][0].isdigit() else 2.0)  # discovery
n = int(rate * seconds)
t0 = time.monotonic()
for i in range(n):
    due = t0 + i / rate
    time.sleep(max(due - time.monotonic(), 0))
    msg = Image(height=480, width=640, encoding="rgb8", step=640 * 3)
    msg.header.stamp = node.get_clock().now().to_msg()
    msg.data = data
    pub.publish(msg)
    p = PoseStamped()
    p.header.stamp = msg.header.stamp
    p.pose.orientation.w = 1.0
    pose_pub.publish(p)
time.sleep(1.0)  # reliable delivery of the last messages
print(n, flush=True)
node.destroy_node()
rclpy.shutdown()
