cmake_minimum_required(VERSION 3.8)
project(fl_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/AccelerationCommand.msg"
  "msg/AppliedCommand.msg"
  "msg/AppliedCommandBatch.msg"
  "msg/ControllerStatus.msg"
  "msg/DatasetStatus.msg"
  "msg/GroundTruth.msg"
  "msg/GroundTruthBatch.msg"
  "msg/KernelExpansion.msg"
  "msg/LearnerStatus.msg"
  "msg/LearningSample.msg"
  "msg/LearningSampleBatch.msg"
  "msg/MismatchModel.msg"
  "msg/PlantStatus.msg"
  "msg/ReferencePreview.msg"
  "msg/TorqueCommand.msg"
  DEPENDENCIES builtin_interfaces std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
