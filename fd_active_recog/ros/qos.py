"""QoS profiles: best-effort sensor streams (accept any publisher), reliable commands and results."""

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.qos_overriding_options import QoSOverridingOptions

SENSOR = qos_profile_sensor_data
COMMAND = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
# Latched results: the last one reaches subscribers that join later.
RESULT = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
# Keyword arguments of every publisher and subscription of the nodes: each topic's history, depth,
# reliability and durability can be set at start as ROS 2 does it, e.g.
# `-p qos_overrides./camera/image_raw.subscription.reliability:=reliable`. rclpy writes an
# override into the profile object it is given, so each call gets a copy of the profiles here.
OVERRIDABLE = {"qos_overriding_options": QoSOverridingOptions.with_default_policies()}
