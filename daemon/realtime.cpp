#include "daemon/realtime.hpp"

#include <pthread.h>
#include <sched.h>
#include <sys/mman.h>

#include <cerrno>
#include <cstring>

namespace imu::daemon {

void lock_process_memory(const RealtimeRequest& request, RealtimeOutcome& outcome) {
  if (!request.lock_memory) return;
  // MCL_ONFAULT: lock pages as they are touched instead of faulting in every mapping at
  // once. Without it each thread's whole 8 MiB stack (Cyclone starts several) becomes
  // resident: ~95 MiB RSS against ~20 with it. The sampling thread prefaults its own stack
  // and allocates before its loop, so the loop still takes no page faults.
  int flags = MCL_CURRENT | MCL_FUTURE;
#ifdef MCL_ONFAULT
  flags |= MCL_ONFAULT;
#endif
  if (mlockall(flags) == 0) {
    outcome.memory_locked = true;
  } else {
    outcome.warnings.push_back(std::string("mlockall failed (") + std::strerror(errno) +
                               "): pages may fault in the sampling loop; raise LimitMEMLOCK");
  }
}

bool set_current_thread_fifo(int priority, const std::string& role, std::vector<std::string>& warnings) {
  if (priority <= 0) return false;
  sched_param param{};
  param.sched_priority = priority;
  const int rc = pthread_setschedparam(pthread_self(), SCHED_FIFO, &param);
  if (rc == 0) return true;
  warnings.push_back("SCHED_FIFO priority " + std::to_string(priority) + " for the " + role +
                     " thread not permitted (" + std::strerror(rc) +
                     "); it runs with normal scheduling. Grant LimitRTPRIO or CAP_SYS_NICE.");
  return false;
}

void name_current_thread(const char* name) {
  char truncated[16] = {};
  std::strncpy(truncated, name, sizeof truncated - 1);
  pthread_setname_np(pthread_self(), truncated);
}

bool pin_current_thread(int cpu, const std::string& role, std::vector<std::string>& warnings) {
  if (cpu < 0) return false;
  cpu_set_t set;
  CPU_ZERO(&set);
  CPU_SET(static_cast<unsigned>(cpu), &set);
  const int rc = pthread_setaffinity_np(pthread_self(), sizeof set, &set);
  if (rc == 0) return true;
  warnings.push_back("cannot pin the " + role + " thread to CPU " + std::to_string(cpu) + " (" + std::strerror(rc) +
                     ")");
  return false;
}

void make_current_thread_realtime(const RealtimeRequest& request, RealtimeOutcome& outcome) {
  outcome.fifo = set_current_thread_fifo(request.fifo_priority, "sampling", outcome.warnings);
  outcome.pinned = pin_current_thread(request.cpu, "sampling", outcome.warnings);
}

void prefault_stack(std::size_t bytes) {
  constexpr std::size_t kMax = 256 * 1024;
  volatile unsigned char buffer[kMax];
  const std::size_t n = bytes < kMax ? bytes : kMax;
  for (std::size_t i = 0; i < n; i += 4096) buffer[i] = 0;
  const unsigned char touched = buffer[0];  // reading back keeps the writes
  (void)touched;
}

}  // namespace imu::daemon
