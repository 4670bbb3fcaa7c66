# DDS types. RosSensorMsgs.idl mirrors ROS 2 sensor_msgs exactly (rmw_cyclonedds wire
# names); ImuFusion.idl holds the project's own topics. The generated C is compiled once
# into imu_idl; consumers include "RosSensorMsgs.h" / "ImuFusion.h".
file(GLOB imu_idl_files CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/*.idl")
idlc_generate(TARGET imu_idl_generated FILES ${imu_idl_files} WARNINGS no-implicit-extensibility)
add_library(imu_idl STATIC)
target_link_libraries(imu_idl PRIVATE imu_idl_generated PUBLIC CycloneDDS::ddsc)
target_include_directories(imu_idl PUBLIC ${CMAKE_CURRENT_BINARY_DIR})
