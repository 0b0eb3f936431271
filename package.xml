<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>fluid_ros</name>
  <version>0.1.0</version>
  <description>ROS 2 testbed for closed-loop fluid resuscitation: RBF-Galerkin receding-horizon
    controller vs PID on the Bighamian 2016 blood-volume model, simulated patient, pump driver,
    MCAP recording.</description>
  <maintainer email="dev@fluid-ros.invalid">fluid_ros developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>fluid_ros_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>type_description_interfaces</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-serial</exec_depend>
  <exec_depend>python3-setuptools</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <!-- rosdep keys whose installer is pip (rosdep/python.yaml): -->
  <exec_depend>casadi-pip</exec_depend>
  <exec_depend>mcap-ros2-support</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <!-- The one list of setup.py's requirements that have no rosdep key (none in ros/rosdistro
       rosdep/base.yaml or python.yaml, checked 2026-08): rosdep cannot install them, pip
       does, at the versions setup.py pins. test/test_packaging.py holds this list and
       setup.py to each other; the README's ROS 2 section points here.
       pip-only: daqp mcap zstandard threadpoolctl
       pip-only, extra trial: dask distributed
       pip-only, extra live: foxglove-sdk
  -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
