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

# The ROS 2 PyPI wheels were built under /opt/python/cp311-cp311 and their exported CMake
# targets still name include dirs there (Python headers, numpy) that do not exist on this
# machine; CMake refuses imported targets with missing include dirs. Drop such entries:
# the generator finds the real Python / numpy headers itself. No-op on a normal ROS install.
function(o2o_drop_missing_include_dirs)
  get_property(_targets DIRECTORY PROPERTY IMPORTED_TARGETS)
  foreach(_target IN LISTS _targets)
    get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
    if(NOT _dirs)
      continue()
    endif()
    set(_kept "")
    foreach(_dir IN LISTS _dirs)
      if(_dir MATCHES "^/opt/python/" AND NOT EXISTS "${_dir}")
        continue()
      endif()
      list(APPEND _kept "${_dir}")
    endforeach()
    set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_kept}")
  endforeach()
endfunction()
o2o_drop_missing_include_dirs()

# Installed libraries find each other and the wheels' libraries without LD_LIBRARY_PATH:
# lib/*.so look next to themselves, the Python extensions in
# lib/python3.X/site-packages/o2o_afford_msgs/ look three levels up (in lib/), and the
# directories of the linked dependencies are kept.
set(CMAKE_INSTALL_RPATH "$ORIGIN;$ORIGIN/../../..")
set(CMAKE_INSTALL_RPATH_USE_LINK_PATH ON)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/PoseSuggestion.msg"
  "msg/AffordanceResult.msg"
  "srv/PredictAffordance.srv"
  DEPENDENCIES std_msgs sensor_msgs geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
