cmake_minimum_required(VERSION 3.8)
project(muster_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/Team.msg"
  "msg/Demonstration.msg"
  "msg/Model.msg"
  "msg/StatusReport.msg"
  "srv/Allocate.srv"
  "srv/SubmitDemonstrations.srv"
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
