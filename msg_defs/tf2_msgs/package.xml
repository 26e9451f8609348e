<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tf2_msgs</name>
  <version>0.36.0</version>
  <description>
    The message tf2_msgs/msg/TFMessage of ROS 2 Jazzy's tf2_msgs (ros2/geometry2), vendored
    because no pip wheel of tf2_msgs exists: msg/TFMessage.msg is the upstream definition,
    so the type name, the fields and the type hash are the ones every ROS tool knows.
    scripts/setup.sh builds it into .venv only; a ROS 2 installation has its own tf2_msgs.
  </description>
  <maintainer email="maintainers@fcp-gait.example.org">fcp_gait_ros maintainers</maintainer>
  <license>BSD</license>
  <url type="repository">https://github.com/ros2/geometry2</url>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>builtin_interfaces</depend>
  <depend>geometry_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
