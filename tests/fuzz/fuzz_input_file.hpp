// The file loaders take a path: each fuzz input is written to one scratch file per process
// (in /dev/shm when there is one, so the disk is not worn), rewritten for every input.
#pragma once

#include <fcntl.h>
#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdlib>
#include <string>

namespace imu::fuzz {

inline std::string scratch_path(const char* suffix) {
  const char* dir = ::access("/dev/shm", W_OK) == 0 ? "/dev/shm" : "/tmp";
  return std::string(dir) + "/imu-fuzz-" + std::to_string(::getpid()) + suffix;
}

// Writes the input; false if the file cannot be written (then the input is skipped).
inline bool write_input(const std::string& path, const std::uint8_t* data, std::size_t size) {
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0600);
  if (fd < 0) return false;
  std::size_t done = 0;
  while (done < size) {
    const ssize_t n = ::write(fd, data + done, size - done);
    if (n <= 0) break;
    done += static_cast<std::size_t>(n);
  }
  ::close(fd);
  return done == size;
}

// Removes the scratch file when the fuzzer exits.
struct ScratchFile {
  explicit ScratchFile(const char* suffix) : path(scratch_path(suffix)) {}
  ~ScratchFile() { ::unlink(path.c_str()); }
  std::string path;
};

}  // namespace imu::fuzz
