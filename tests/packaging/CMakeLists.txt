# Tests of the target build and of the Debian package.
#
# Native builds: the package installed into a throwaway root (deb_install_test.sh).
# Cross builds (cmake/aarch64-linux-gnu.cmake, run through CMAKE_CROSSCOMPILING_EMULATOR):
# the target's imuctl replay against the host's, and the target's imu-fusiond on the simulated
# board talking to the host's imuctl over DDS and the control socket. Both need a host build's
# imuctl (IMU_HOST_IMUCTL; tools/run-arm64-tests builds it in build/).
find_package(Python3 COMPONENTS Interpreter)

if(NOT CMAKE_CROSSCOMPILING)
  find_program(IMU_DPKG_DEB dpkg-deb)
  if(IMU_DPKG_DEB)
    add_test(NAME packaging.deb_install
      COMMAND "${CMAKE_CURRENT_SOURCE_DIR}/deb_install_test.sh"
              --source-dir "${PROJECT_SOURCE_DIR}" --build-dir "${PROJECT_BINARY_DIR}"
              --cpack "${CMAKE_CPACK_COMMAND}")
    # Packs the whole build (strip, dpkg-shlibdeps, compression) before installing it.
    set_tests_properties(packaging.deb_install PROPERTIES
      SKIP_RETURN_CODE 77 TIMEOUT 600 LABELS packaging RUN_SERIAL TRUE)
  endif()
elseif(CMAKE_CROSSCOMPILING_EMULATOR AND Python3_Interpreter_FOUND)
  set(IMU_HOST_IMUCTL "${PROJECT_SOURCE_DIR}/build/tools/imuctl" CACHE FILEPATH
      "imuctl of a native build, compared with and talking to the target build")
  string(JOIN " " imu_emulator ${CMAKE_CROSSCOMPILING_EMULATOR})

  # 20000 cycles (70 s) of a BROAD recording: converged, magnetometer in use. The tolerance,
  # 1e-6 deg, is far below any sensor's noise and far above rounding (seen: 6e-14 deg).
  add_test(NAME cross.replay_matches_host
    COMMAND "${CMAKE_CURRENT_SOURCE_DIR}/cross_replay_test.sh"
            --emulator "${imu_emulator}" --target-imuctl "$<TARGET_FILE:imuctl>"
            --host-imuctl "${IMU_HOST_IMUCTL}"
            --recording "${IMU_SHARED_DIR}/data/broad/01_undisturbed_slow_rotation_A"
            --rows 20000 --tolerance-deg 1e-6)
  # DDS domain 91 (this folder's range is 90-99).
  add_test(NAME cross.daemon_to_host
    COMMAND "${CMAKE_CURRENT_SOURCE_DIR}/cross_daemon_test.sh"
            --emulator "${imu_emulator}" --target-fusiond "$<TARGET_FILE:imu-fusiond>"
            --host-imuctl "${IMU_HOST_IMUCTL}" --config "${PROJECT_SOURCE_DIR}/config/sim.yaml"
            --domain 91)
  set_tests_properties(cross.replay_matches_host cross.daemon_to_host PROPERTIES
    SKIP_RETURN_CODE 77 TIMEOUT 300 LABELS cross ENVIRONMENT "${IMU_TEST_ENVIRONMENT}")
endif()
