# imuctl: one executable, one file per subcommand (tools/imuctl/<name>_command.cpp), each
# registering itself with the command table in tools/imuctl/command_registry.hpp.
# The offline pipeline (tools/imuctl/offline_run.*: replay and the simulated daemon) is the
# library imu_offline, used by imuctl, the benchmarks and the tools tests alike.
add_library(imu_offline STATIC imuctl/offline_run.cpp)
target_include_directories(imu_offline PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(imu_offline PUBLIC imu_daemon_core PRIVATE imu_warnings)

# The view page is its own file, compiled in as bytes (generated at build time).
set(view_page_inc "${CMAKE_CURRENT_BINARY_DIR}/generated/view_page_bytes.inc")
add_custom_command(OUTPUT "${view_page_inc}"
  COMMAND ${CMAKE_COMMAND} -DINPUT=${CMAKE_CURRENT_SOURCE_DIR}/imuctl/view_page.html -DOUTPUT=${view_page_inc}
          -P ${CMAKE_CURRENT_SOURCE_DIR}/imuctl/view_page.cmake
  DEPENDS imuctl/view_page.html imuctl/view_page.cmake
  COMMENT "Embedding tools/imuctl/view_page.html" VERBATIM)

file(GLOB imuctl_sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/imuctl/*.cpp")
list(REMOVE_ITEM imuctl_sources "${CMAKE_CURRENT_SOURCE_DIR}/imuctl/offline_run.cpp")
add_executable(imuctl ${imuctl_sources} "${view_page_inc}")
target_include_directories(imuctl PRIVATE ${PROJECT_SOURCE_DIR} "${CMAKE_CURRENT_BINARY_DIR}/generated")
target_link_libraries(imuctl PRIVATE imu_offline imu_daemon_core CLI11::CLI11 imu_warnings)
# The commands share heavy headers (CLI11, nlohmann/json, the DDS types, Eigen): compiled in
# two batches instead of one file at a time, imuctl takes a third of the compile time.
if(IMU_UNITY_BUILD)
  imu_compile_in_batches(imuctl 2)
endif()
install(TARGETS imuctl RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
imu_install_man_page(imuctl/imuctl.1 imuctl)

if(IMU_BUILD_BENCHMARKS)
  find_package(benchmark REQUIRED)
  file(GLOB bench_sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/bench/*.cpp")
  foreach(src ${bench_sources})
    get_filename_component(name ${src} NAME_WE)
    add_executable(${name} ${src})
    target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
    target_link_libraries(${name} PRIVATE imu_offline imu_daemon_core benchmark::benchmark imu_warnings)
    target_compile_definitions(${name} PRIVATE IMU_SHARED_DIR="${IMU_SHARED_DIR}"
      IMU_SOURCE_DIR="${PROJECT_SOURCE_DIR}" IMU_FUSIOND_PATH="$<TARGET_FILE:imu-fusiond>")
    if(name MATCHES "^(estimator|service|sim_accuracy)_benchmark$")  # they price the daemon's cycle
      imu_link_filter_optimised(${name})
    endif()
  endforeach()
endif()
