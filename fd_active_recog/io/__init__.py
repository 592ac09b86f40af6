"""Data in and out without ROS: message <-> array conversions, rosbag2 bags, image files, and
pairing images with camera poses."""
