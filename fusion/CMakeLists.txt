# fusion: pure math. No I/O, threads, clocks or DDS; depends on Eigen only.
file(GLOB imu_fusion_sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/*.cpp")
add_library(imu_fusion STATIC ${imu_fusion_sources})
target_include_directories(imu_fusion PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(imu_fusion PUBLIC Eigen3::Eigen PRIVATE imu_warnings)
if(IMU_FILTER_LTO)  # imu_link_filter_optimised, in the top-level CMakeLists.txt
  target_compile_options(imu_fusion PRIVATE $<$<CONFIG:Release>:-flto=auto -ffat-lto-objects>)
endif()
