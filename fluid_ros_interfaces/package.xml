<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>fluid_ros_interfaces</name>
  <version>0.1.0</version>
  <description>Messages of the fluid_ros testbed for closed-loop fluid resuscitation: the
    simulated patient's step and session end, the sensor's sample, the controller's decision,
    plan and estimate. Units are in the field names (_ml, _ml_min, _min, _ms, _s).</description>
  <maintainer email="dev@fluid-ros.invalid">fluid_ros developers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>
  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
