<?xml version="1.0"?>
<package format="3">
  <name>fd_active_recog_interfaces</name>
  <version>0.1.0</version>
  <description>Typed interfaces of fd_active_recog: the Recognize action.</description>
  <maintainer email="dev@fd-active-recog.invalid">fd_active_recog developers</maintainer>
  <license>Apache-2.0</license>
  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>
  <depend>geometry_msgs</depend>
  <depend>action_msgs</depend>
  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>
  <export><build_type>ament_cmake</build_type></export>
</package>
