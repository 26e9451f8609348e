cmake_minimum_required(VERSION 3.16)
project(fcp_gait_msgs)

# An ordinary rosidl interface package: it builds with colcon in any ROS 2 Jazzy
# workspace, and with plain cmake + make against the pip-installed Jazzy wheels
# (scripts/setup.sh).  The one difference is handled at the end of this file.

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/LegState.msg"
  "msg/LegCommand.msg"
  "msg/ForeLegPosition.msg"
  "msg/Contact.msg"
  "msg/InMode4.msg"
  "msg/SteeringCommand.msg"
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)

# Pip-wheel workaround (see the file): the wheels' exported include directories.
include(${CMAKE_CURRENT_SOURCE_DIR}/cmake/fix_pip_wheel_includes.cmake)

ament_package()
