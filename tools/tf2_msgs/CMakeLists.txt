# tf2_msgs (messages only) for a pip-installed ROS 2 Jazzy venv: the index has no tf2_msgs
# wheel, so tools/tf2_msgs/build.sh generates its typesupport (C, C++, FastDDS, introspection,
# Python) here. Same package name, type name and .msg text as geometry2's tf2_msgs 0.36 (Jazzy),
# so /tf is the standard tf2_msgs/msg/TFMessage on the wire, in bags and in viewers.
cmake_minimum_required(VERSION 3.8)
project(tf2_msgs)
find_package(ament_cmake REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(rosidl_default_generators REQUIRED)
rosidl_generate_interfaces(${PROJECT_NAME} "msg/TFMessage.msg" DEPENDENCIES geometry_msgs)
ament_export_dependencies(rosidl_default_runtime)
ament_package()
