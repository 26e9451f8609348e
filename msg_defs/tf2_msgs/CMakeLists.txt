cmake_minimum_required(VERSION 3.16)
project(tf2_msgs)

# tf2_msgs/msg/TFMessage (/tf, /tf_static) for the pip-installed Jazzy, which has no tf2_msgs
# wheel: the upstream message definition, generated like any rosidl interface package.
# Only TFMessage is vendored (nothing here uses TF2Error or the services).

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TFMessage.msg"
  DEPENDENCIES builtin_interfaces geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)

include(${CMAKE_CURRENT_SOURCE_DIR}/../cmake/fix_pip_wheel_includes.cmake)

ament_package()
