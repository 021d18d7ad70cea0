# o2o_afford_msgs: the interface package of o2o_afford_ros (ament_cmake + rosidl).
#
# Builds the same way in a colcon workspace of a full ROS 2 Jazzy install and, as
# tools/setup.sh does it, with plain CMake into a Python venv that holds the ROS 2 PyPI
# wheels (-DCMAKE_INSTALL_PREFIX=$VIRTUAL_ENV, AMENT_PREFIX_PATH=CMAKE_PREFIX_PATH=$VIRTUAL_ENV).
cmake_minimum_required(VERSION 3.16)
project(o2o_afford_msgs)

if(NOT CMAKE_CXX_STANDARD)
  set(CMAKE_CXX_STANDARD 17)
endif()

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(sensor_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

# The PyPI wheels' include-dir fix-up and the install RPATH (cmake/pip_wheel_fixes.cmake).
include(${CMAKE_CURRENT_SOURCE_DIR}/cmake/pip_wheel_fixes.cmake)
o2o_drop_missing_include_dirs()

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/PoseSuggestion.msg"
  "msg/AffordanceResult.msg"
  "srv/PredictAffordance.srv"
  DEPENDENCIES std_msgs sensor_msgs geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
