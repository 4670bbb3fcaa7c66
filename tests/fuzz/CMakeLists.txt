# libFuzzer targets for every parser that reads outside input: the config loader, the
# calibration files, the control protocol and the replay CSV. Built only on request
# (-DIMU_FUZZ=ON) and only with clang (libFuzzer is clang's); tools/run-fuzzers configures
# build-fuzz with clang-14 and -fsanitize=fuzzer-no-link,address,undefined for the libraries
# and runs each target for a bounded time on its committed corpus (corpus/<target>/).
option(IMU_FUZZ "Build the libFuzzer targets (clang only)" OFF)
if(NOT IMU_FUZZ)
  return()
endif()
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(WARNING "IMU_FUZZ=ON needs clang (libFuzzer); fuzz targets skipped with ${CMAKE_CXX_COMPILER_ID}")
  return()
endif()

function(imu_add_fuzzer name)
  add_executable(fuzz_${name} ${name}_fuzzer.cpp)
  target_include_directories(fuzz_${name} PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(fuzz_${name} PRIVATE ${ARGN} imu_warnings)
  target_compile_options(fuzz_${name} PRIVATE -fsanitize=fuzzer,address,undefined)
  target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer,address,undefined)
endfunction()

imu_add_fuzzer(config imu_daemon_core)
imu_add_fuzzer(calibration imu_daemon_core)
imu_add_fuzzer(control_protocol imu_daemon_core)
imu_add_fuzzer(replay_csv imu_hal)
