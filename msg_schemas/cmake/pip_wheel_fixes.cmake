# Shared by msg_schemas/CMakeLists.txt and the fallback interface packages under
# msg_schemas/fallback/ (include() it after the find_package calls).
#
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

# Installed libraries find each other and the wheels' libraries without LD_LIBRARY_PATH:
# lib/*.so look next to themselves, the Python extensions in
# lib/python3.X/site-packages/<package>/ look three levels up (in lib/), and the
# directories of the linked dependencies are kept.
set(CMAKE_INSTALL_RPATH "$ORIGIN;$ORIGIN/../../..")
set(CMAKE_INSTALL_RPATH_USE_LINK_PATH ON)
