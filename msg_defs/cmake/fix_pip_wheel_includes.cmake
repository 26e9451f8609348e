# Pip-wheel workaround shared by the interface packages of msg_defs/ (fcp_gait_msgs and the
# vendored tf2_msgs); include() it after find_package() and rosidl_generate_interfaces().
#
# The ROS 2 wheels on the Python package index export their
# <pkg>::<pkg>__rosidl_generator_py targets with the include directories of the machine
# that built them (e.g. /opt/python/cp311-cp311/include/python3.11), which do not exist
# here, and cmake's generate step rejects a target that "includes non-existent path".
# For every such imported target, the missing directories are replaced by this Python's
# own include directories.  In a normal ROS 2 install every exported directory exists,
# so nothing is changed; -DFCP_FIX_PIP_WHEEL_INCLUDES=OFF disables it entirely.
option(FCP_FIX_PIP_WHEEL_INCLUDES
  "Replace non-existent include directories of imported *__rosidl_generator_py targets" ON)
if(FCP_FIX_PIP_WHEEL_INCLUDES)
  get_directory_property(_fcp_imported IMPORTED_TARGETS)
  set(_fcp_python_found FALSE)
  foreach(_target IN LISTS _fcp_imported)
    if(NOT _target MATCHES "__rosidl_generator_py$")
      continue()
    endif()
    get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
    if(NOT _dirs)
      continue()
    endif()
    set(_kept "")
    set(_missing FALSE)
    foreach(_dir IN LISTS _dirs)
      if(_dir MATCHES "^\\$<" OR EXISTS "${_dir}")
        list(APPEND _kept "${_dir}")
      else()
        set(_missing TRUE)
      endif()
    endforeach()
    if(NOT _missing)
      continue()
    endif()
    if(NOT _fcp_python_found)
      find_package(Python3 REQUIRED COMPONENTS Interpreter Development NumPy)
      set(_fcp_python_found TRUE)
    endif()
    list(APPEND _kept ${Python3_INCLUDE_DIRS} ${Python3_NumPy_INCLUDE_DIRS})
    list(REMOVE_DUPLICATES _kept)
    message(STATUS "${PROJECT_NAME}: ${_target}: include directories of the wheel build "
      "machine replaced by ${Python3_INCLUDE_DIRS} ${Python3_NumPy_INCLUDE_DIRS}")
    set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_kept}")
  endforeach()
endif()

