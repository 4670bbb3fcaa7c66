# The real /dev/i2c-N path under test: libimu_i2c_shim.so is an LD_PRELOAD library that plays
# an i2c-dev adapter with the register-level simulated board behind it (see i2c_shim.cpp), so
# hal::LinuxI2cBus and imu-fusiond run unmodified against it.
add_library(imu_i2c_shim SHARED i2c_shim.cpp)
target_include_directories(imu_i2c_shim PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(imu_i2c_shim PRIVATE imu_hal_sim imu_warnings ${CMAKE_DL_LIBS})
# Export only the interposed libc functions and the shim's C API: the copies of the project's
# own code inside must never interpose the host program's (same names, maybe other versions).
set_target_properties(imu_i2c_shim PROPERTIES CXX_VISIBILITY_PRESET hidden VISIBILITY_INLINES_HIDDEN ON)
# A fortified build would turn our definitions of open() into inline wrappers.
target_compile_options(imu_i2c_shim PRIVATE -U_FORTIFY_SOURCE)
target_link_options(imu_i2c_shim PRIVATE -Wl,--exclude-libs,ALL)
# Every symbol resolved at link time -- except in a sanitizer build, where the runtime the
# instrumented code calls lives in the executable the shim is preloaded into.
if(NOT IMU_SANITIZE)
  target_link_options(imu_i2c_shim PRIVATE -Wl,--no-undefined)
endif()

# The test executables (one per *_test.cpp). The shim must be preloaded into the test process
# itself, which gtest_discover_tests cannot pass (CMake 3.25 mangles a multi-entry
# ENVIRONMENT), so each is one plain ctest entry with ENVIRONMENT set as a property.
set(shim_test_environment "LD_PRELOAD=$<TARGET_FILE:imu_i2c_shim>" ${IMU_TEST_ENVIRONMENT})
if(IMU_SANITIZE MATCHES "address")
  # ASan wants its runtime first in the library list; a preloaded library comes before it.
  list(APPEND shim_test_environment "ASAN_OPTIONS=verify_asan_link_order=0")
endif()

file(GLOB shim_test_sources CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/*_test.cpp")
foreach(src ${shim_test_sources})
  get_filename_component(name ${src} NAME_WE)
  add_executable(${name} ${src})
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(${name} PRIVATE imu_daemon_core imu_hal imu_test_main imu_warnings ${CMAKE_DL_LIBS})
  target_compile_definitions(${name} PRIVATE "IMU_I2C_SHIM_PATH=\"$<TARGET_FILE:imu_i2c_shim>\"")
  add_dependencies(${name} imu_i2c_shim)
  add_test(NAME shim.${name} COMMAND ${name})
  set_tests_properties(shim.${name} PROPERTIES
    ENVIRONMENT "${shim_test_environment}"
    TIMEOUT 300 LABELS shim)
endforeach()
