// Real-time set-up of the sampling thread. Each step that the system refuses (no
// CAP_SYS_NICE / RLIMIT_RTPRIO, no RLIMIT_MEMLOCK) is reported, and the service carries on
// with normal scheduling rather than fail.
#pragma once

#include <cstddef>
#include <string>
#include <vector>

namespace imu::daemon {

struct RealtimeRequest {
  int fifo_priority = 50;  // 0: keep SCHED_OTHER
  bool lock_memory = true;
  int cpu = -1;  // -1: any CPU
};

struct RealtimeOutcome {
  bool fifo = false;
  bool memory_locked = false;
  bool pinned = false;
  std::vector<std::string> warnings;  // one line each, for the log
};

// mlockall for the whole process; call once before starting threads.
void lock_process_memory(const RealtimeRequest& request, RealtimeOutcome& outcome);
// SCHED_FIFO at `priority` for the calling thread (0: leave it as it is); a refusal adds one
// warning naming the thread's `role` and returns false.
bool set_current_thread_fifo(int priority, const std::string& role, std::vector<std::string>& warnings);
// Names the calling thread (what `top -H`, `ps -L` and /proc/PID/task/*/comm show); at most
// 15 characters are kept.
void name_current_thread(const char* name);
// Pins the calling thread to `cpu` (-1: leave it); a refusal adds one warning naming the
// thread's `role` and returns false.
bool pin_current_thread(int cpu, const std::string& role, std::vector<std::string>& warnings);
// Scheduling and affinity of the calling (sampling) thread.
void make_current_thread_realtime(const RealtimeRequest& request, RealtimeOutcome& outcome);
// Touches `bytes` of stack so page faults happen now, not in the loop.
void prefault_stack(std::size_t bytes);

}  // namespace imu::daemon
