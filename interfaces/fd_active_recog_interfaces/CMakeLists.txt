cmake_minimum_required(VERSION 3.8)
project(fd_active_recog_interfaces)
find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(action_msgs REQUIRED)
find_package(Python3 REQUIRED COMPONENTS Interpreter Development NumPy)

# The ros-jazzy PyPI wheels export their Python typesupport targets with the include folder of
# the machine that built them (/opt/python/cp311-cp311/...): point those at this Python's.
foreach(target IN ITEMS geometry_msgs action_msgs builtin_interfaces unique_identifier_msgs service_msgs
                         std_msgs)
  if(TARGET ${target}::${target}__rosidl_generator_py)
    get_target_property(dirs ${target}::${target}__rosidl_generator_py INTERFACE_INCLUDE_DIRECTORIES)
    list(TRANSFORM dirs REPLACE "^/opt/python/[^/]+/include/python[0-9.]+$" "${Python3_INCLUDE_DIRS}")
    list(TRANSFORM dirs REPLACE "^/opt/python/.*/numpy/_core/include$" "${Python3_NumPy_INCLUDE_DIRS}")
    set_target_properties(${target}::${target}__rosidl_generator_py PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${dirs}")
  endif()
endforeach()

rosidl_generate_interfaces(${PROJECT_NAME}
  "action/Recognize.action"
  DEPENDENCIES geometry_msgs action_msgs)
ament_export_dependencies(rosidl_default_runtime)
ament_package()
