cmake_minimum_required(VERSION 3.25)
project(imu-fusiond VERSION 0.1.0 DESCRIPTION "Multi-IMU attitude and heading reference service" LANGUAGES C CXX)

# ---- Build settings ---------------------------------------------------------
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(IMU_WERROR "Treat compiler warnings as errors (on in CI)" OFF)
set(IMU_SANITIZE "" CACHE STRING "Sanitizers to build with, e.g. address,undefined")
option(IMU_BUILD_TESTS "Build the test suite" ON)
option(IMU_BUILD_BENCHMARKS "Build the benchmarks" ON)
option(IMU_UNITY_BUILD "Compile imuctl and the daemon library in two batches of files each (a third of their build time); OFF checks that every file compiles alone" ON)
option(IMU_MERGE_TESTS "One test executable per area (tests/<area>), compiled in batches of files, instead of one per file" ON)
# Reference data outside the repository (data/broad/: the BROAD recordings). The benchmarks read
# it; the tests that need it are skipped when the folder is absent.
set(IMU_SHARED_DIR "${PROJECT_SOURCE_DIR}/../shared" CACHE PATH "Folder with the reference data (data/broad/)")

# Compiles TARGET's sources as a unity build in BATCHES batches of about equal numbers of files
# (IMU_UNITY_BUILD, IMU_MERGE_TESTS): shared heavy headers are compiled once per batch.
function(imu_compile_in_batches target batches)
  get_target_property(sources ${target} SOURCES)
  list(LENGTH sources count)
  math(EXPR batch_size "(${count} + ${batches} - 1) / ${batches}")
  set_target_properties(${target} PROPERTIES UNITY_BUILD ON UNITY_BUILD_BATCH_SIZE ${batch_size})
endfunction()

add_library(imu_warnings INTERFACE)
target_compile_options(imu_warnings INTERFACE
  $<$<COMPILE_LANGUAGE:CXX>:-Wall -Wextra -Wpedantic -Wshadow -Wconversion -Wno-sign-conversion
  -Wnon-virtual-dtor -Wold-style-cast -Woverloaded-virtual -Wdouble-promotion>
  $<$<BOOL:${IMU_WERROR}>:-Werror>)
if(IMU_SANITIZE)
  add_compile_options(-fsanitize=${IMU_SANITIZE} -fno-omit-frame-pointer -fno-sanitize-recover=all)
  add_link_options(-fsanitize=${IMU_SANITIZE})
endif()

# Link-time optimisation of the filter (GCC, Release). fusion's objects carry GCC's IR beside
# their machine code. The programs that run the filter every cycle, and the benchmarks that
# price it, link through imu_link_filter_optimised(): inlining across fusion's files takes 6-8 %
# off a sample. Every other program links the machine code alone (-fno-lto), as an
# optimised link costs about 10 s.
set(IMU_FILTER_LTO OFF)
if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND NOT IMU_SANITIZE)
  set(IMU_FILTER_LTO ON)
  add_link_options("$<$<CONFIG:Release>:$<IF:$<BOOL:$<TARGET_PROPERTY:IMU_FILTER_LTO>>,-flto=auto,-fno-lto>>")
endif()
function(imu_link_filter_optimised target)
  set_target_properties(${target} PROPERTIES IMU_FILTER_LTO ON)
endfunction()

include(GNUInstallDirs)

# Installs the manual page PAGE of PROGRAM (next to it in the tree, e.g. imuctl/imuctl.1) into
# man/manN, gzip-compressed without a timestamp as Debian policy asks (reproducible packages).
# Built with the program, so that a build of just the program can be installed and packed.
function(imu_install_man_page page program)
  get_filename_component(name ${page} NAME)
  string(REGEX MATCH "[0-9]$" section ${name})
  set(source ${CMAKE_CURRENT_SOURCE_DIR}/${page})
  set(compressed ${CMAKE_CURRENT_BINARY_DIR}/${name}.gz)
  add_custom_command(OUTPUT ${compressed}
    COMMAND sh -c "gzip -9nc \"$1\" > \"$2\"" sh ${source} ${compressed}
    DEPENDS ${source} VERBATIM)
  add_custom_target(man_${name} DEPENDS ${compressed})
  add_dependencies(${program} man_${name})
  install(FILES ${compressed} DESTINATION ${CMAKE_INSTALL_MANDIR}/man${section})
endfunction()

# ---- Dependencies (Debian packages, installed by tools/install-deps) --------
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(CycloneDDS 0.10 REQUIRED)
find_package(yaml-cpp REQUIRED)
find_package(spdlog REQUIRED)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(ZLIB REQUIRED)
find_package(Threads REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(GPIODCXX REQUIRED IMPORTED_TARGET libgpiodcxx)
pkg_check_modules(SYSTEMD REQUIRED IMPORTED_TARGET libsystemd)

# Every DDS participant started by a test or the quick start stays on loopback.
set(IMU_LOOPBACK_DDS_URI "file://${CMAKE_CURRENT_SOURCE_DIR}/config/cyclonedds-loopback.xml")

# ---- The product, dependencies pointing one way: fusion <- hal <- daemon ----
add_subdirectory(fusion)
add_subdirectory(hal)
add_subdirectory(idl)
add_subdirectory(daemon)
add_subdirectory(tools)

# Install layout and the Debian package.
include(cmake/packaging.cmake)

if(IMU_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()
