cmake_minimum_required(VERSION 3.16)
project(fcp_gait_msgs)

# An ordinary rosidl interface package: it builds with colcon in any ROS 2 Jazzy
# workspace, and with plain cmake + make against the pip-installed Jazzy wheels
# (scripts/setup.sh).  The one difference is handled at the end of this file.

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/LegState.msg"
  "msg/LegCommand.msg"
  "msg/ForeLegPosition.msg"
  "msg/Contact.msg"
  "msg/InMode4.msg"
  "msg/SteeringCommand.msg"
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)

# Pip-wheel workaround.  The ROS 2 wheels on the Python package index export their
# <pkg>::<pkg>__rosidl_generator_py targets with the include directories of the machine
# that built them (e.g. /opt/python/cp311-cp311/include/python3.11), which do not exist
# here, and cmake's generate step rejects a target that "includes non-existent path".
# For every such imported target, the missing directories are replaced by this Python's
# own include directories.  In a normal ROS 2 install every exported directory exists,
# so nothing is changed; -DFCP_GAIT_MSGS_FIX_PIP_WHEEL_INCLUDES=OFF disables it entirely.
option(FCP_GAIT_MSGS_FIX_PIP_WHEEL_INCLUDES
  "Replace non-existent include directories of imported *__rosidl_generator_py targets" ON)
if(FCP_GAIT_MSGS_FIX_PIP_WHEEL_INCLUDES)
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
    message(STATUS "fcp_gait_msgs: ${_target}: include directories of the wheel build "
      "machine replaced by ${Python3_INCLUDE_DIRS} ${Python3_NumPy_INCLUDE_DIRS}")
    set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_kept}")
  endforeach()
endif()

ament_package()
