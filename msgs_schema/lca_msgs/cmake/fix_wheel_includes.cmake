# Included by CMakeLists.txt after project(): a plain `colcon build` on the ros-jazzy-* PyPI wheels and pip's
# build (msgs_schema/build_backend.py) both need it; on a ROS install from packages nothing matches (a no-op).
#
# The ros-jazzy-* wheels' exported targets (e.g. std_msgs::std_msgs__rosidl_generator_py) carry the
# include directories of the machine the wheels were built on: a Python include under
# /opt/python/cp3XX-cp3XX/include/python3.X and that Python's numpy include. CMake refuses imported
# targets with non-existent include paths, so at the end of each directory this maps those two onto
# the paths of the interpreter the build runs with (Python3_INCLUDE_DIRS, Python3_NumPy_INCLUDE_DIRS).
# Nothing outside the build tree is written.
function(_lca_fix_wheel_includes)
  get_property(_targets DIRECTORY PROPERTY IMPORTED_TARGETS)
  foreach(_t IN LISTS _targets)
    get_target_property(_inc ${_t} INTERFACE_INCLUDE_DIRECTORIES)
    if(_inc)
      set(_new "")
      foreach(_d IN LISTS _inc)
        if(_d MATCHES "^/opt/python/[^/]+/include/python")
          list(APPEND _new ${Python3_INCLUDE_DIRS})
        elseif(_d MATCHES "^/opt/python/.*numpy.*/include")
          list(APPEND _new ${Python3_NumPy_INCLUDE_DIRS})
        else()
          list(APPEND _new "${_d}")
        endif()
      endforeach()
      set_target_properties(${_t} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_new}")
    endif()
  endforeach()
endfunction()
cmake_language(DEFER CALL _lca_fix_wheel_includes)
