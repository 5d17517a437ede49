cmake_minimum_required(VERSION 3.16)
project(semantic_nav_msgs)
find_package(ament_cmake REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(nav_msgs REQUIRED)
find_package(vision_msgs REQUIRED)
find_package(action_msgs REQUIRED)
find_package(rosidl_default_generators REQUIRED)
rosidl_generate_interfaces(${PROJECT_NAME}
  "action/NavigateToPlace.action"
  "msg/BoostedDetection.msg"
  "msg/BoostedDetectionArray.msg"
  "msg/PlacePosterior.msg"
  "msg/Room.msg"
  "msg/RoomArray.msg"
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs nav_msgs vision_msgs action_msgs)
ament_export_dependencies(rosidl_default_runtime)
ament_package()
