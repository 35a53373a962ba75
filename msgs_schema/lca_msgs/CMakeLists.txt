cmake_minimum_required(VERSION 3.8)
project(lca_msgs)

# the ros-jazzy-* PyPI wheels name their build machine's Python include dirs (a no-op on other installs)
include(cmake/fix_wheel_includes.cmake)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(action_msgs REQUIRED)
find_package(unique_identifier_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/Reference.msg"
  "msg/Trajectory.msg"
  "msg/Dual.msg"
  "msg/PlantState.msg"
  "msg/SolveRequest.msg"
  "action/Solve.action"
  DEPENDENCIES std_msgs builtin_interfaces action_msgs unique_identifier_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
