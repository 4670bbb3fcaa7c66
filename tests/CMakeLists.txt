# One GoogleTest executable per tests/<area>/<name>_test.cpp. Every test process gets the
# loopback-only Cyclone DDS configuration before any participant exists.
include(GoogleTest)

set(IMU_TEST_ENVIRONMENT
  "CYCLONEDDS_URI=${IMU_LOOPBACK_DDS_URI}"
  "IMU_SOURCE_DIR=${PROJECT_SOURCE_DIR}"
  "IMU_SHARED_DIR=${PROJECT_SOURCE_DIR}/../shared"
  "IMU_BINARY_DIR=${PROJECT_BINARY_DIR}"
  "IMU_FUSIOND=$<TARGET_FILE:imu-fusiond>"
  "IMUCTL=$<TARGET_FILE:imuctl>")

if(EXISTS "${CMAKE_CURRENT_SOURCE_DIR}/shim/CMakeLists.txt")
  add_subdirectory(shim)
endif()

function(imu_add_test_area area)
  file(GLOB test_sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/${area}/*_test.cpp")
  foreach(src ${test_sources})
    get_filename_component(name ${src} NAME_WE)
    add_executable(${name} ${src})
    target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
    target_link_libraries(${name} PRIVATE ${ARGN} GTest::gtest GTest::gmock GTest::gtest_main imu_warnings)
    gtest_discover_tests(${name}
      DISCOVERY_MODE PRE_TEST
      DISCOVERY_TIMEOUT 60
      PROPERTIES ENVIRONMENT "${IMU_TEST_ENVIRONMENT}" TIMEOUT 300 LABELS ${area})
  endforeach()
endfunction()

imu_add_test_area(fusion imu_fusion)
imu_add_test_area(hal imu_hal_sim imu_hal)
imu_add_test_area(daemon imu_daemon_core)
imu_add_test_area(tools imu_daemon_core)
