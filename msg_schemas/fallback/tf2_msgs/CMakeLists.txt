# Fallback tf2_msgs (msg/TFMessage only) for the pip-only route; built by tools/setup.sh when
# Python cannot import tf2_msgs (msg_schemas/fallback/README.md).
cmake_minimum_required(VERSION 3.16)
project(tf2_msgs)

if(NOT CMAKE_CXX_STANDARD)
  set(CMAKE_CXX_STANDARD 17)
endif()

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(geometry_msgs REQUIRED)

include(${CMAKE_CURRENT_SOURCE_DIR}/../../cmake/pip_wheel_fixes.cmake)
o2o_drop_missing_include_dirs()

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TFMessage.msg"
  DEPENDENCIES builtin_interfaces geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
