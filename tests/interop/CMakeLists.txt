# Interop with the other DDS vendor ROS 2 uses by default: a Fast DDS subscriber that knows
# only ROS 2's sensor_msgs/msg/Imu reads rt/imu/data from imu-fusiond (Cyclone DDS). The type
# support is generated at build time by fastddsgen from the project's own ROS-style IDL (no
# -typeobject: Cyclone 0.10 would then discard the reader's announcement, see dds-notes.md).
find_package(fastcdr QUIET)
find_package(fastrtps 2.9 QUIET)
find_program(IMU_FASTDDSGEN fastddsgen)
if(NOT fastrtps_FOUND OR NOT fastcdr_FOUND OR NOT IMU_FASTDDSGEN)
  message(WARNING "tests/interop skipped: needs libfastrtps-dev and fastddsgen (tools/install-deps)")
  return()
endif()

set(ros_idl "${PROJECT_SOURCE_DIR}/idl/RosSensorMsgs.idl")
set(gen_dir "${CMAKE_CURRENT_BINARY_DIR}/fastdds_types")
set(gen_sources
  "${gen_dir}/RosSensorMsgs.cxx" "${gen_dir}/RosSensorMsgs.h"
  "${gen_dir}/RosSensorMsgsPubSubTypes.cxx" "${gen_dir}/RosSensorMsgsPubSubTypes.h")
add_custom_command(
  OUTPUT ${gen_sources}
  COMMAND ${CMAKE_COMMAND} -E make_directory "${gen_dir}"
  COMMAND ${IMU_FASTDDSGEN} -replace -d "${gen_dir}" "${ros_idl}"
  DEPENDS "${ros_idl}"
  COMMENT "fastddsgen: Fast DDS type support for ROS 2 sensor_msgs from RosSensorMsgs.idl"
  VERBATIM)
# Generated code: built without the project's warning flags, its headers seen as system ones.
add_library(imu_fastdds_ros_types STATIC ${gen_sources})
target_include_directories(imu_fastdds_ros_types SYSTEM PUBLIC "${gen_dir}")
target_link_libraries(imu_fastdds_ros_types PUBLIC fastrtps fastcdr)
target_compile_options(imu_fastdds_ros_types PRIVATE -w)

file(GLOB interop_test_sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/*_test.cpp")
foreach(src ${interop_test_sources})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(${name} PRIVATE imu_fastdds_ros_types imu_test_main imu_warnings)
  gtest_discover_tests(${name}
    DISCOVERY_MODE PRE_TEST
    DISCOVERY_TIMEOUT 60
    PROPERTIES ENVIRONMENT "${IMU_TEST_ENVIRONMENT}" TIMEOUT 300 LABELS interop)
endforeach()
