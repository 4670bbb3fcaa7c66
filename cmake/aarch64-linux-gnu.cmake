# Cross-compiling imu-fusiond for 64-bit ARM Linux (Raspberry-Pi-class boards) with Debian's
# cross compiler and the :arm64 multiarch -dev packages (tools/install-cross-deps).
#   cmake -S . -B build-arm64 -G Ninja --toolchain cmake/aarch64-linux-gnu.cmake \
#         -Dyaml-cpp_DIR=$PWD/build-arm64/deps/root/usr/lib/aarch64-linux-gnu/cmake/yaml-cpp
# (tools/run-arm64-tests does exactly this, then builds and runs the emulated tests; the
# Debian package of such a build is for arm64, see cmake/packaging.cmake.)
#
# No sysroot: the target libraries live in the host's multiarch directories
# (/usr/lib/aarch64-linux-gnu, /usr/include/aarch64-linux-gnu), which Debian's
# aarch64-linux-gnu-g++ searches by itself and CMake's find_* search once it knows the
# library architecture. The host's /usr/bin/idlc generates the DDS code (Cyclone's CMake
# package looks for an idlc program when CMAKE_CROSSCOMPILING is set).
set(CMAKE_SYSTEM_NAME Linux)
set(CMAKE_SYSTEM_PROCESSOR aarch64)
set(CMAKE_LIBRARY_ARCHITECTURE aarch64-linux-gnu)

set(CMAKE_C_COMPILER aarch64-linux-gnu-gcc)
set(CMAKE_CXX_COMPILER aarch64-linux-gnu-g++)

# pkg-config must read the arm64 .pc files (libgpiodcxx, libsystemd), not the host's. Debian's
# per-triplet pkg-config wrapper is not installed by default, so the host pkg-config is pointed
# at the target's directories (the toolchain file is read again at every re-configure).
set(ENV{PKG_CONFIG_LIBDIR} "/usr/lib/aarch64-linux-gnu/pkgconfig:/usr/share/pkgconfig")

# Test executables run on the build machine through user-mode emulation. The aarch64 loader
# and libc are libc6:arm64's (/lib/ld-linux-aarch64.so.1, /lib/aarch64-linux-gnu), installed
# with the :arm64 -dev packages. Deliberately no `-L /usr/aarch64-linux-gnu`: that makes qemu
# load the cross toolchain's ld.so (libc6-arm64-cross, 2.36-8cross1) while the libraries pull
# in libc6:arm64's libc.so.6 (2.36-9+deb12u15); with the two glibc builds mixed, the first
# pthread_create spins forever (seen: every Cyclone DDS participant hung in "create_thread: gc").
find_program(IMU_QEMU_AARCH64 qemu-aarch64)
if(IMU_QEMU_AARCH64)
  set(CMAKE_CROSSCOMPILING_EMULATOR "${IMU_QEMU_AARCH64}")
endif()
