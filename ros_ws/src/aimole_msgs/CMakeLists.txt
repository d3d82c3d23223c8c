cmake_minimum_required(VERSION 3.8)
project(aimole_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(action_msgs REQUIRED)
find_package(trajectory_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/InputTrajectory.msg"
  "msg/TrialResult.msg"
  "msg/LearningProgress.msg"
  "action/LearnMotion.action"
  DEPENDENCIES std_msgs builtin_interfaces action_msgs trajectory_msgs
)

# The pip-wheel builds of ROS 2 export include directories of the machine they were built on,
# which CMake's generate step rejects. Drop entries that do not exist; on a regular ROS install
# every entry exists and this loop changes nothing.
get_property(_aimole_imported_targets DIRECTORY PROPERTY IMPORTED_TARGETS)
foreach(_target IN LISTS _aimole_imported_targets)
  get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
  if(_dirs)
    set(_existing "")
    foreach(_dir IN LISTS _dirs)
      if(_dir MATCHES "^\\$<" OR EXISTS "${_dir}")
        list(APPEND _existing "${_dir}")
      endif()
    endforeach()
    set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_existing}")
  endif()
endforeach()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
