# fusion: pure math. No I/O, threads, clocks or DDS; depends on Eigen only.
file(GLOB imu_fusion_sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/*.cpp")
add_library(imu_fusion STATIC ${imu_fusion_sources})
target_include_directories(imu_fusion PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(imu_fusion PUBLIC Eigen3::Eigen PRIVATE imu_warnings)
