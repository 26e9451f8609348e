<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>fcp_gait_ros</name>
  <version>0.1.0</version>
  <description>
    Follow-the-Contact-Point (FCP) gait control of a 20-legged centipede robot as a ROS 2
    node graph (one node per leg), simulated in PyBullet.
  </description>
  <maintainer email="maintainers@fcp-gait.example.org">fcp_gait_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- ROS 2 packages (in this repo's .venv: the ros-jazzy-* wheels of requirements.txt) -->
  <depend>rclpy</depend>
  <depend>builtin_interfaces</depend>
  <depend>std_msgs</depend>
  <depend>geometry_msgs</depend>
  <depend>visualization_msgs</depend>
  <depend>rosgraph_msgs</depend>
  <!-- this repo's interface package, msg_defs/ -->
  <depend>fcp_gait_msgs</depend>

  <!-- Python libraries: rosdep keys of rosdistro's rosdep/python.yaml; each is a pip name
       in setup.py's install_requires and requirements.txt.  The *-pip keys and
       mcap-ros2-support install from pip (no Debian/Ubuntu package);
       mcap-ros2-support brings the `mcap` package with it (no key of its own). -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-pydantic</exec_depend>
  <exec_depend>python3-pybullet-pip</exec_depend>
  <exec_depend>mcap-ros2-support</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-psutil</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-setproctitle</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-pytest-timeout</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-catkin-pkg</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
