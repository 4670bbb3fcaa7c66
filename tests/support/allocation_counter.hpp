// Counts the global operator new's calls while g_counting is set: the no-allocation checks of
// the real-time path. It replaces the global operator new and delete, so include it in one
// source file of a test executable of its own (IMU_STANDALONE_TEST_EXECUTABLES in
// tests/CMakeLists.txt), never in a merged one.
#pragma once

#include <atomic>
#include <cstdlib>
#include <new>

namespace imu::test {
inline std::atomic<long> g_allocations{0};
inline std::atomic<bool> g_counting{false};
}  // namespace imu::test

// GCC pairs malloc/free with the replaced operators it inlines and warns falsely.
#pragma GCC diagnostic push
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
void* operator new(std::size_t size) {
  if (imu::test::g_counting.load(std::memory_order_relaxed))
    imu::test::g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(size != 0 ? size : 1)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
#pragma GCC diagnostic pop
