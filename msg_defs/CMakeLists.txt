cmake_minimum_required(VERSION 3.8)
project(modal_jump_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

set(msg_files
  "msg/ModeState.msg"
  "msg/TouchdownTarget.msg"
  "msg/PhaseEvent.msg"
  "msg/Efficiency.msg"
  "msg/ContactState.msg"
)

rosidl_generate_interfaces(${PROJECT_NAME}
  ${msg_files}
  DEPENDENCIES std_msgs
)

# Python wheels of ROS 2 (PyPI) export *__rosidl_generator_py targets whose include
# path points at the machine that built the wheels (/opt/python/...).  On such an
# install, point them at this interpreter's Python and NumPy headers.  On a regular
# ROS 2 install (apt / source) the paths exist and nothing is changed.
find_package(Python3 REQUIRED COMPONENTS Interpreter Development NumPy)
foreach(_dep std_msgs builtin_interfaces)
  set(_tgt "${_dep}::${_dep}__rosidl_generator_py")
  if(TARGET ${_tgt})
    get_target_property(_inc ${_tgt} INTERFACE_INCLUDE_DIRECTORIES)
    set(_stale FALSE)
    foreach(_d IN LISTS _inc)
      if(NOT EXISTS "${_d}")
        set(_stale TRUE)
      endif()
    endforeach()
    if(_stale)
      set_target_properties(${_tgt} PROPERTIES
        INTERFACE_INCLUDE_DIRECTORIES "${Python3_INCLUDE_DIRS};${Python3_NumPy_INCLUDE_DIRS}")
    endif()
  endif()
endforeach()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
