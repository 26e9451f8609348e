<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>fcp_gait_msgs</name>
  <version>0.1.0</version>
  <description>
    Interfaces of the Follow-the-Contact-Point (FCP) gait graph of fcp_gait_ros: leg state
    and leg command (simulator and leg nodes), fore-leg position, Contact and In-Mode-4
    (between leg nodes), and the operator's steering command.
  </description>
  <maintainer email="maintainers@fcp-gait.example.org">fcp_gait_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>builtin_interfaces</depend>
  <depend>std_msgs</depend>
  <depend>geometry_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
