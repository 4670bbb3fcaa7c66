# Where `cmake --install` puts imu-fusiond, and its Debian package (CPack DEB).
#
#   cmake --install build --prefix /opt/imu          everything under /opt/imu
#   DESTDIR=/tmp/stage cmake --install build-pkg/amd64   a /usr build staged as on the target
#   cpack --config build-pkg/amd64/CPackConfig.cmake     imu-fusiond_<version>_<arch>.deb
#   (tools/build-packages builds the amd64 and the arm64 package.)
#
# With the prefix /usr (the package) the files land where Debian bookworm expects them and where
# systemd/imu-fusiond.service looks:
#   /usr/sbin/imu-fusiond  /usr/bin/imuctl
#   /lib/systemd/system/imu-fusiond.service
#   /usr/lib/sysusers.d/imu-fusiond.conf  /usr/lib/tmpfiles.d/imu-fusiond.conf
#   /etc/imu-fusion/imu-fusiond.yaml (a conffile)  /usr/share/doc/imu-fusiond/...
# With any other prefix, /etc and /lib become <prefix>/etc and <prefix>/lib, so that an install
# into a scratch prefix never writes outside it. The binaries' install rules are next to their
# targets (daemon/CMakeLists.txt, tools/CMakeLists.txt).
include_guard(GLOBAL)
include(GNUInstallDirs)

set(IMU_PACKAGE_NAME imu-fusiond)
set(IMU_PACKAGE_VERSION ${PROJECT_VERSION})
set(IMU_SYSTEMD_UNIT imu-fusiond.service)
set(IMU_SYSUSERS_NAME imu-fusiond.conf)
set(IMU_TMPFILES_NAME imu-fusiond.conf)
# Must agree with systemd/imu-fusiond.tmpfiles and the config's storage/control defaults.
set(IMU_STATE_DIR /var/lib/imu-fusion)
set(IMU_RUNTIME_DIR /run/imu-fusion)
set(IMU_CONFIG_DIR /etc/imu-fusion)

set(IMU_PACKAGE_MAINTAINER "imu-fusiond maintainers <imu-fusiond@example.org>"
    CACHE STRING "Maintainer field of the Debian package (Name <address>)")
set(IMU_PACKAGE_COPYRIGHT_HOLDER "the imu-fusiond authors" CACHE STRING "Copyright holder in the package's copyright file")
# lintian wants a year in the notice (copyright-without-copyright-notice otherwise).
string(TIMESTAMP imu_year "%Y" UTC)  # honours SOURCE_DATE_EPOCH
set(IMU_PACKAGE_COPYRIGHT "${imu_year} ${IMU_PACKAGE_COPYRIGHT_HOLDER}")
# The project's license (LICENSE at the top of the tree), as a Debian/SPDX short name; the
# copyright file's License paragraph (debian/copyright.in) carries its standard notice.
set(IMU_PACKAGE_LICENSE Apache-2.0)

# Installs FILE as DIR/NAME where DIR is USR_DIR under the prefix /usr and PREFIX/REL_DIR
# otherwise. Decided when installing, not when configuring: cpack installs with the prefix /usr
# whatever the build was configured with. file(INSTALL) puts DESTDIR in front either way.
function(imu_install_system_file file rel_dir usr_dir name)
  install(CODE "
    if(CMAKE_INSTALL_PREFIX STREQUAL \"/usr\")
      set(_imu_dir \"${usr_dir}\")
    else()
      set(_imu_dir \"\${CMAKE_INSTALL_PREFIX}/${rel_dir}\")
    endif()
    file(INSTALL DESTINATION \"\${_imu_dir}\" TYPE FILE RENAME \"${name}\"
         PERMISSIONS OWNER_READ OWNER_WRITE GROUP_READ WORLD_READ FILES \"${file}\")
  ")
endfunction()

imu_install_system_file("${PROJECT_SOURCE_DIR}/systemd/imu-fusiond.service"
                        lib/systemd/system /lib/systemd/system ${IMU_SYSTEMD_UNIT})
imu_install_system_file("${PROJECT_SOURCE_DIR}/config/imu-fusiond.yaml"
                        etc/imu-fusion ${IMU_CONFIG_DIR} imu-fusiond.yaml)
# systemd reads these from /usr/lib (not lib/<multiarch>): fixed names, not CMAKE_INSTALL_LIBDIR.
install(FILES "${PROJECT_SOURCE_DIR}/systemd/imu-fusiond.sysusers" DESTINATION lib/sysusers.d
        RENAME ${IMU_SYSUSERS_NAME})
install(FILES "${PROJECT_SOURCE_DIR}/systemd/imu-fusiond.tmpfiles" DESTINATION lib/tmpfiles.d
        RENAME ${IMU_TMPFILES_NAME})

# Documentation: the configuration reference, the project README (if there is one: the unit's
# Documentation= names it), the copyright file and the changelog Debian policy asks for.
set(imu_pkg_dir "${PROJECT_BINARY_DIR}/packaging")
string(TIMESTAMP IMU_PACKAGE_DATE "%a, %d %b %Y %H:%M:%S +0000" UTC)  # honours SOURCE_DATE_EPOCH
configure_file("${CMAKE_CURRENT_LIST_DIR}/debian/copyright.in" "${imu_pkg_dir}/copyright" @ONLY)
configure_file("${CMAKE_CURRENT_LIST_DIR}/debian/changelog.in" "${imu_pkg_dir}/changelog" @ONLY)
# -n: no name or time stamp in the gzip header, so the same changelog gives the same bytes.
execute_process(COMMAND gzip -9nc "${imu_pkg_dir}/changelog" OUTPUT_FILE "${imu_pkg_dir}/changelog.gz"
                RESULT_VARIABLE imu_gzip_result)
if(NOT imu_gzip_result EQUAL 0)
  message(FATAL_ERROR "gzip of the package changelog failed: ${imu_gzip_result}")
endif()
install(FILES "${imu_pkg_dir}/copyright" "${imu_pkg_dir}/changelog.gz" DESTINATION ${CMAKE_INSTALL_DOCDIR})
install(FILES "${PROJECT_SOURCE_DIR}/config/README.md" DESTINATION ${CMAKE_INSTALL_DOCDIR} RENAME configuration.md)
if(EXISTS "${PROJECT_SOURCE_DIR}/README.md")
  install(FILES "${PROJECT_SOURCE_DIR}/README.md" DESTINATION ${CMAKE_INSTALL_DOCDIR})
endif()

# ---- Debian package ---------------------------------------------------------------------------
# Debian's name of the target architecture (the toolchain file makes it aarch64 -> arm64).
if(CMAKE_SYSTEM_PROCESSOR MATCHES "^(aarch64|arm64)$")
  set(imu_deb_arch arm64)
elseif(CMAKE_SYSTEM_PROCESSOR MATCHES "^(x86_64|AMD64|amd64)$")
  set(imu_deb_arch amd64)
else()
  execute_process(COMMAND dpkg --print-architecture OUTPUT_VARIABLE imu_deb_arch OUTPUT_STRIP_TRAILING_WHITESPACE)
endif()

foreach(script postinst prerm postrm)
  configure_file("${CMAKE_CURRENT_LIST_DIR}/debian/${script}.in" "${imu_pkg_dir}/${script}" @ONLY)
endforeach()
# Everything under /etc is a conffile: dpkg keeps the administrator's edits on upgrade.
file(WRITE "${imu_pkg_dir}/conffiles" "${IMU_CONFIG_DIR}/imu-fusiond.yaml\n")

set(CPACK_GENERATOR DEB)
set(CPACK_PACKAGE_NAME ${IMU_PACKAGE_NAME})
set(CPACK_PACKAGE_VERSION ${IMU_PACKAGE_VERSION})
set(CPACK_PACKAGE_CONTACT "${IMU_PACKAGE_MAINTAINER}")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "multi-IMU attitude and heading reference service")
# Lines of at most 80 characters (Debian policy); CPack indents them in the control file.
string(JOIN "\n" CPACK_PACKAGE_DESCRIPTION
  "imu-fusiond reads several MPU-9250 inertial sensors behind a TCA9548A I2C"
  "multiplexer, fuses them into one attitude estimate and publishes it on"
  "Cyclone DDS with ROS 2 compatible topics. It runs as a systemd service under"
  "its own user; imuctl shows its state, replays recordings and calibrates.")
set(CPACK_PACKAGE_FILE_NAME "${IMU_PACKAGE_NAME}_${IMU_PACKAGE_VERSION}_${imu_deb_arch}")
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
set(CPACK_DEBIAN_PACKAGE_ARCHITECTURE ${imu_deb_arch})
set(CPACK_DEBIAN_PACKAGE_SECTION misc)
set(CPACK_DEBIAN_PACKAGE_PRIORITY optional)
# Install with DESTDIR and the prefix /usr, whatever prefix the build was configured with (a
# /usr/local developer build packages the same), so that /etc and /lib land in the package as
# such. With CPACK_SET_DESTDIR, cpack installs with CMAKE_INSTALL_PREFIX = CPACK_INSTALL_PREFIX.
set(CPACK_SET_DESTDIR ON)
set(CPACK_INSTALL_PREFIX /usr)
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
set(CPACK_STRIP_FILES ON)
# Depends from the shared libraries the binaries link (dpkg-shlibdeps), plus what the
# maintainer scripts run: systemd-sysusers and systemd-tmpfiles.
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
set(CPACK_DEBIAN_PACKAGE_DEPENDS "systemd | systemd-standalone-sysusers")
set(CPACK_DEBIAN_PACKAGE_CONTROL_EXTRA
  "${imu_pkg_dir}/postinst" "${imu_pkg_dir}/prerm" "${imu_pkg_dir}/postrm" "${imu_pkg_dir}/conffiles")
set(CPACK_DEBIAN_PACKAGE_CONTROL_STRICT_PERMISSION TRUE)
# Read by cpack itself (not by cmake): see the file for why.
configure_file("${CMAKE_CURRENT_LIST_DIR}/CPackProjectConfig.cmake.in" "${imu_pkg_dir}/CPackProjectConfig.cmake" @ONLY)
set(CPACK_PROJECT_CONFIG_FILE "${imu_pkg_dir}/CPackProjectConfig.cmake")
include(CPack)
