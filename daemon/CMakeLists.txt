# daemon: time, threads, DDS, control, systemd. main.cpp is the service entry point;
# everything else is a library that tests and imuctl link too.
file(GLOB imu_daemon_sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/*.cpp")
list(REMOVE_ITEM imu_daemon_sources "${CMAKE_CURRENT_SOURCE_DIR}/main.cpp")
add_library(imu_daemon_core STATIC ${imu_daemon_sources})
target_include_directories(imu_daemon_core PUBLIC ${PROJECT_SOURCE_DIR})
# The simulator is the core's own business (the simulated board it builds, the sim: section's
# types in daemon/sim_config.hpp): code that uses hal/sim itself links imu_hal_sim itself.
target_link_libraries(imu_daemon_core
  PUBLIC imu_hal imu_fusion imu_idl yaml-cpp spdlog::spdlog nlohmann_json::nlohmann_json
         Threads::Threads PkgConfig::SYSTEMD
  PRIVATE imu_hal_sim imu_warnings)
target_compile_definitions(imu_daemon_core PUBLIC IMU_VERSION="${PROJECT_VERSION}")
if(IMU_UNITY_BUILD)  # the files share spdlog, yaml-cpp, the DDS types and Eigen: two batches
  imu_compile_in_batches(imu_daemon_core 2)
endif()

add_executable(imu-fusiond main.cpp)
target_link_libraries(imu-fusiond PRIVATE imu_daemon_core imu_warnings)
imu_link_filter_optimised(imu-fusiond)
install(TARGETS imu-fusiond RUNTIME DESTINATION ${CMAKE_INSTALL_SBINDIR})
imu_install_man_page(imu-fusiond.8 imu-fusiond)
