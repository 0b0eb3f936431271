cmake_minimum_required(VERSION 3.20)
project(fluid_ros_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/PatientStep.msg"
  "msg/SessionEnd.msg"
  "msg/SensorSample.msg"
  "msg/ControllerDecision.msg"
  "msg/ControllerEstimate.msg"
  "msg/ControllerPlan.msg"
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
