"""QoS profiles: best-effort sensor streams (accept any publisher), reliable commands and results."""

from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data

SENSOR = qos_profile_sensor_data
COMMAND = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
