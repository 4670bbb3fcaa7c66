# One GoogleTest executable per tests/<area>/<name>_test.cpp. Every test process gets the
# loopback-only Cyclone DDS configuration before any participant exists.
include(GoogleTest)

# The loopback URI is also set per test (ctest's ENVIRONMENT) so that it is in place even
# for a process that is not a GoogleTest executable.
set(IMU_TEST_ENVIRONMENT "CYCLONEDDS_URI=${IMU_LOOPBACK_DDS_URI}")

# One entry point for all test executables; see support/test_main.cpp for why the paths are
# compiled in.
add_library(imu_test_main STATIC support/test_main.cpp)
target_include_directories(imu_test_main PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(imu_test_main PUBLIC GTest::gtest GTest::gmock PRIVATE imu_warnings)
target_compile_definitions(imu_test_main PRIVATE
  "IMU_TEST_CYCLONEDDS_URI=\"${IMU_LOOPBACK_DDS_URI}\""
  "IMU_TEST_SOURCE_DIR=\"${PROJECT_SOURCE_DIR}\""
  "IMU_TEST_SHARED_DIR=\"${IMU_SHARED_DIR}\""
  "IMU_TEST_BINARY_DIR=\"${PROJECT_BINARY_DIR}\""
  "IMU_TEST_FUSIOND=\"$<TARGET_FILE:imu-fusiond>\""
  "IMU_TEST_IMUCTL=\"$<TARGET_FILE:imuctl>\"")
# Tests start these programs.
add_dependencies(imu_test_main imu-fusiond imuctl)

if(EXISTS "${CMAKE_CURRENT_SOURCE_DIR}/shim/CMakeLists.txt")
  add_subdirectory(shim)
endif()
if(EXISTS "${CMAKE_CURRENT_SOURCE_DIR}/interop/CMakeLists.txt")
  add_subdirectory(interop)
endif()
if(EXISTS "${CMAKE_CURRENT_SOURCE_DIR}/packaging/CMakeLists.txt")
  add_subdirectory(packaging)
endif()

# Executables whose tests measure the daemon's own loop (rate, overruns) while another reader
# stalls, or record its live output at rate and check that nothing was lost: they run alone, so
# that the suite's other processes on a 2-core machine are not what they measure.
set(IMU_SERIAL_TEST_EXECUTABLES daemon_process_test record_command_test)
# Kept out of the area executables (IMU_MERGE_TESTS): the serial ones, the three that replace
# the global operator new to count allocations, and the sampler's fault tests (the arm64 stage
# builds them alone, tools/run-arm64-tests).
set(IMU_STANDALONE_TEST_EXECUTABLES ${IMU_SERIAL_TEST_EXECUTABLES} board_physics_test imu_array_reader_test
  board_estimator_allocation_test sampler_fault_test)

function(imu_add_test_executable name area sources libs)
  add_executable(${name} ${sources})
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(${name} PRIVATE ${libs} imu_test_main imu_warnings)
  # The test code itself at -O1 (the libraries it tests keep the build type's -O3): about a
  # third less compile time for the suite, same IEEE results (no fast-math, no contraction).
  if(CMAKE_BUILD_TYPE STREQUAL "Release")
    target_compile_options(${name} PRIVATE -O1)
  endif()
  set(serial FALSE)
  if(name IN_LIST IMU_SERIAL_TEST_EXECUTABLES)
    set(serial TRUE)
  endif()
  gtest_discover_tests(${name}
    DISCOVERY_MODE PRE_TEST
    DISCOVERY_TIMEOUT 60
    PROPERTIES ENVIRONMENT "${IMU_TEST_ENVIRONMENT}" TIMEOUT 300 LABELS ${area} RUN_SERIAL ${serial})
endfunction()

# One executable per tests/<area>/<name>_test.cpp, or (IMU_MERGE_TESTS) one <area>_tests for
# the area compiled in three batches of files: GoogleTest and the project headers are then
# compiled a few times instead of once per file. ctest still runs every test in a process of
# its own, under the same GoogleTest name.
function(imu_add_test_area area)
  file(GLOB test_sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/${area}/*_test.cpp")
  set(merged "")
  foreach(src ${test_sources})
    get_filename_component(name ${src} NAME_WE)
    if(IMU_MERGE_TESTS AND NOT name IN_LIST IMU_STANDALONE_TEST_EXECUTABLES)
      list(APPEND merged ${src})
    else()
      imu_add_test_executable(${name} ${area} "${src}" "${ARGN}")
    endif()
  endforeach()
  if(merged)
    imu_add_test_executable(${area}_tests ${area} "${merged}" "${ARGN}")
    imu_compile_in_batches(${area}_tests 3)
  endif()
endfunction()

imu_add_test_area(fusion imu_fusion)
imu_add_test_area(hal imu_hal_sim imu_hal)
imu_add_test_area(daemon imu_daemon_core)
imu_add_test_area(tools imu_offline imu_daemon_core)

if(EXISTS "${CMAKE_CURRENT_SOURCE_DIR}/fuzz/CMakeLists.txt")
  add_subdirectory(fuzz)
endif()

# Change indication (tools/bench/change-indication): the estimator's outputs on fixed inputs
# against the files committed in tests/change_indication/. Needs the Release benchmarks, so it
# runs in the main build only (the sanitizer and arm64 builds have no benchmarks).
if(IMU_BUILD_BENCHMARKS)
  add_test(NAME ChangeIndication.EstimatorOutputsAreTheCommittedOnes
           COMMAND ${PROJECT_SOURCE_DIR}/tools/bench/change-indication ${PROJECT_BINARY_DIR})
  set_tests_properties(ChangeIndication.EstimatorOutputsAreTheCommittedOnes PROPERTIES
    LABELS golden SKIP_RETURN_CODE 77 TIMEOUT 300
    ENVIRONMENT "${IMU_TEST_ENVIRONMENT};IMU_SHARED_DIR=${IMU_SHARED_DIR}")
endif()

# Every C++ source as .clang-format lays it out, by clang-format 14 (Debian bookworm's; other
# versions lay some lines out differently). Skipped without it or outside a git checkout.
add_test(NAME Style.EveryCppSourceIsClangFormatted
         COMMAND sh -c "cf=$(command -v clang-format-14 || command -v clang-format) && \
git rev-parse --git-dir >/dev/null 2>&1 || exit 77; \
git ls-files -z '*.cpp' '*.hpp' '*.h' | xargs -0 \"$cf\" --dry-run -Werror"
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(Style.EveryCppSourceIsClangFormatted PROPERTIES LABELS style SKIP_RETURN_CODE 77 TIMEOUT 120)
