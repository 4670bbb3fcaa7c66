# hal: buses, chip drivers, recordings; hal/sim: the register-level simulated board.
file(GLOB imu_hal_sources CONFIGURE_DEPENDS
  "${CMAKE_CURRENT_SOURCE_DIR}/*.cpp" "${CMAKE_CURRENT_SOURCE_DIR}/recording/*.cpp")
add_library(imu_hal STATIC ${imu_hal_sources})
target_include_directories(imu_hal PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(imu_hal PUBLIC imu_fusion PkgConfig::GPIODCXX ZLIB::ZLIB PRIVATE imu_warnings)

file(GLOB imu_hal_sim_sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/sim/*.cpp")
add_library(imu_hal_sim STATIC ${imu_hal_sim_sources})
target_include_directories(imu_hal_sim PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(imu_hal_sim PUBLIC imu_hal imu_fusion PRIVATE imu_warnings)
