"""The ROS 2 face: thin nodes that convert messages at the edge and drive the ROS-free engine."""
