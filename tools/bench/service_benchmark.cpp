// What the running service costs: imu-fusiond on the simulated four-sensor board
// (config/sim.yaml), measured from outside as an integrator would see it.
//
//   service_benchmark [--seconds 20] [--rate 100 --rate 280 ...] [--fusiond PATH] [--config FILE]
//                     [--subscriber-priority N] [--set KEY=VALUE ...]   (--set goes to the daemon)
//                     [--repeat N] [--pinned-cpu CPU|-1] [--wake paced,every_cycle]
//
// Each rate runs with the threads where the scheduler puts them ("any") and with the sampler
// and the publisher pinned to one CPU (default the last; -1 leaves those rows out), each with
// every --wake mode (sampler.publisher_wake; default both: paced, the default, and
// every_cycle, the way before it). --repeat N alternates them N times and prints the medians:
// this machine's noise is larger than most differences, so only figures from one run are
// compared.
// Per rate it starts the daemon (own temp state dir, socket and DDS domain), waits for it to
// publish, then for the window measures:
//   CPU      the daemon's threads' time on a CPU over the window (/proc/PID/task/*/schedstat,
//            exact; see process_cpu_s), % of one core;
//   floor    two bare threads doing only the hand-off at that rate, with the daemon's SPSC queue,
//            doorbell and pacer (HandoffDoorbell, PublisherPacer) and woken the same way:
//            every_cycle, a timer wake-up and a ring the other waits for; paced, two timer
//            wake-ups and a ring only for a late record;
//   sim      the cost of the simulated chips and physics alone (same board, same drivers,
//            timed in this process on a manual clock), % of one core at that rate — the part
//            of the daemon's CPU that real hardware would not cost;
//   RSS      VmRSS at the end of the window (VmHWM in brackets);
//   latency  subscriber receive time (CLOCK_MONOTONIC) − the sample's read stamp
//            (Attitude.stamp_monotonic_ns, CLOCK_MONOTONIC at the bus read), p50/p99/max;
//   jitter   the sampler's own period jitter histogram (status over the control socket);
//   lost     gaps in Attitude.cycle at a reliable subscriber + the sampler's queue drops.
// The subscriber (this process and the DDS threads it starts) runs SCHED_FIFO at
// --subscriber-priority (default 20; 0 = normal scheduling), as a vehicle's consumer of a
// 100 Hz attitude would: otherwise what is measured on a loaded machine is the subscriber
// waiting for a time slice, not the service. The daemon is started with normal scheduling
// and applies its own configuration (sampler.realtime_priority) as in production.
// Defaults: 100 Hz and the highest rate the bus budget allows at 400 kHz (80 % of 359.7 Hz).
#include <pthread.h>
#include <sched.h>
#include <signal.h>
#include <spawn.h>
#include <sys/syscall.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <fcntl.h>

#include <algorithm>
#include <map>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <cerrno>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "ImuFusion.h"
#include "daemon/config.hpp"
#include "daemon/control_server.hpp"
#include "daemon/dds_reader.hpp"
#include "daemon/handoff_doorbell.hpp"
#include "daemon/publisher_pacer.hpp"
#include "daemon/realtime.hpp"
#include "daemon/service.hpp"
#include "daemon/sim_config.hpp"
#include "daemon/spsc_queue.hpp"
#include "hal/bus_timing.hpp"
#include "hal/clock.hpp"
#include "hal/imu_array_reader.hpp"
#include "hal/sim/board_physics.hpp"
#include "hal/sim/simulated_board.hpp"
#include "hal/sleeper.hpp"
#include "hal/tca9548a.hpp"

extern char** environ;

namespace {

namespace fs = std::filesystem;
using namespace imu;

double monotonic_s() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<double>(ts.tv_sec) + static_cast<double>(ts.tv_nsec) * 1e-9;
}

// CPU time of every thread of a process, in seconds: the sum over /proc/PID/task/*/schedstat
// of the first field (time on a CPU, ns, the scheduler's exact account). Not utime+stime from
// /proc/PID/stat: with tick-based accounting (CONFIG_TICK_CPU_ACCOUNTING, the usual kernel) those
// are sampled at the tick, which a thread waking at a fixed 100 Hz aliases with (the same daemon
// measured 1.2 % or 2.7 % "user" from one run to the next).
double process_cpu_s(pid_t pid) {
  std::error_code ec;
  double total_ns = 0.0;
  for (const auto& task : fs::directory_iterator("/proc/" + std::to_string(pid) + "/task", ec)) {
    std::ifstream in(task.path() / "schedstat");
    unsigned long long on_cpu_ns = 0;
    if (in >> on_cpu_ns) total_ns += static_cast<double>(on_cpu_ns);
  }
  return total_ns * 1e-9;
}

double status_kib(pid_t pid, const char* key) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind(key, 0) == 0) return std::atof(line.c_str() + std::strlen(key) + 1);
  }
  return 0.0;
}

double quantile(std::vector<double> v, double q) {
  if (v.empty()) return 0.0;
  std::sort(v.begin(), v.end());
  const auto i = static_cast<std::size_t>(q * static_cast<double>(v.size() - 1) + 0.5);
  return v[std::min(i, v.size() - 1)];
}

// The floor under any service built this way, on this machine: two threads doing nothing but
// the daemon's hand-off — one wakes on an absolute timer at `rate_hz` (SCHED_FIFO 50, as the
// sampler) and hands its time over an SPSC queue, the other (normal scheduling, as the
// publisher) takes it, woken as publisher_wake says (every_cycle: the doorbell rung after each
// push; paced: its own timer, the doorbell only when it finds nothing) — for `seconds`.
// Returns their CPU time as a fraction of one core. On a VM a wake-up costs far more than on
// bare metal; this line says how much of CPU_% is that.
double handoff_floor_fraction(double rate_hz, double seconds, int cpu, bool paced) {
  daemon::HandoffDoorbell doorbell(paced);
  if (!doorbell.valid()) return 0.0;
  daemon::SpscQueue<double, 64> queue;
  std::atomic<bool> stop{false};
  std::atomic<pid_t> tids[2] = {0, 0};
  std::thread timer([&] {
    tids[0] = static_cast<pid_t>(::syscall(SYS_gettid));
    std::vector<std::string> ignored;  // a refusal leaves normal scheduling, as in the daemon
    daemon::pin_current_thread(cpu, "hand-off timer", ignored);
    daemon::set_current_thread_fifo(50, "hand-off timer", ignored);
    const auto period_ns = static_cast<std::int64_t>(1e9 / rate_hz);
    timespec next{};
    clock_gettime(CLOCK_MONOTONIC, &next);
    while (!stop.load()) {
      const std::int64_t t = next.tv_sec * 1'000'000'000LL + next.tv_nsec + period_ns;
      next.tv_sec = t / 1'000'000'000LL;
      next.tv_nsec = t % 1'000'000'000LL;
      clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &next, nullptr);
      if (queue.try_push(monotonic_s())) doorbell.pushed();
    }
  });
  std::thread consumer([&] {
    tids[1] = static_cast<pid_t>(::syscall(SYS_gettid));
    std::vector<std::string> ignored;
    daemon::pin_current_thread(cpu, "hand-off consumer", ignored);
    sched_param param{};
    pthread_setschedparam(pthread_self(), SCHED_OTHER, &param);
    daemon::PublisherPacer pacer(1.0 / rate_hz);
    const auto has_work = [&queue] { return queue.size_approx() > 0; };
    while (!stop.load()) {
      doorbell.await(has_work, pacer.has_due() ? pacer.due_s() : 0.0, 100);
      double handoff_s = 0.0;
      while (queue.try_pop(handoff_s)) pacer.on_record(handoff_s);
    }
  });
  const auto thread_cpu_s = [](pid_t tid) {
    std::ifstream in("/proc/self/task/" + std::to_string(tid) + "/schedstat");
    unsigned long long ns = 0;
    in >> ns;
    return static_cast<double>(ns) * 1e-9;
  };
  for (int i = 0; i < 1000 && (tids[0] == 0 || tids[1] == 0); ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  std::this_thread::sleep_for(std::chrono::milliseconds(500));
  const double c0 = thread_cpu_s(tids[0]) + thread_cpu_s(tids[1]);
  const double t0 = monotonic_s();
  std::this_thread::sleep_for(std::chrono::duration<double>(seconds));
  const double fraction = (thread_cpu_s(tids[0]) + thread_cpu_s(tids[1]) - c0) / (monotonic_s() - t0);
  stop = true;
  timer.join();
  consumer.join();
  return fraction;
}

// CPU the simulated chips + physics + drivers take per second at `rate_hz`, timed here.
double simulation_cpu_fraction(const daemon::Config& config, double rate_hz) {
  hal::ManualClock clock(0.0);
  hal::sim::BoardPhysics physics(daemon::simulation_params(config));
  hal::sim::SimulatedBoard board(hal::sim::thesis_board_wiring(), physics, clock, hal::kFastModeHz);
  hal::Tca9548a mux(board.bus(), 0x70, nullptr);
  hal::ImuArrayReader reader(board.bus(), &mux,
                             hal::thesis_board_sensors(daemon::chip_config_from(config.board.sensors[0], rate_hz)));
  hal::ManualClockSleeper sleeper(clock);
  reader.initialise(sleeper);
  std::vector<hal::SensorReading> readings(4);
  const int cycles = static_cast<int>(rate_hz * 20.0);
  timespec a{}, b{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &a);
  long long valid = 0;
  for (int i = 0; i < cycles; ++i) {
    clock.advance(1.0 / rate_hz);
    valid += reader.read_cycle(readings, clock);
  }
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &b);
  const double cpu_s = static_cast<double>(b.tv_sec - a.tv_sec) + static_cast<double>(b.tv_nsec - a.tv_nsec) * 1e-9;
  if (valid < 4LL * cycles * 9 / 10) {
    std::fprintf(stderr, "simulation cost: only %lld of %d sensor reads valid\n", valid, 4 * cycles);
  }
  return cpu_s / (cycles / rate_hz);
}

struct Result {
  double rate_hz = 0, cpu_pct = 0, sim_pct = 0, floor_pct = 0, rss_mib = 0, hwm_mib = 0;
  double lat_p50_us = 0, lat_p99_us = 0, lat_max_us = 0;
  double jit_p50_us = 0, jit_p99_us = 0, jit_max_us = 0;
  long long received = 0, lost = 0, queue_drops = 0, overruns = 0;
  double woken_pct = 0;  // records for which the sampler woke the publisher (status: publisher_wakeups / cycles)
  bool ok = false;
  std::string error;
};

Result measure(const std::string& fusiond, const std::string& config_path, const std::vector<std::string>& sets,
               double rate_hz, double seconds, int domain_id) {
  Result res;
  res.rate_hz = rate_hz;
  const fs::path dir =
      fs::temp_directory_path() / ("imu-service-bench-" + std::to_string(getpid()) + "-" + std::to_string(domain_id));
  fs::create_directories(dir);
  const std::string socket = (dir / "ctl.sock").string();
  const std::string log = (dir / "daemon.log").string();
  std::vector<std::string> args = {fusiond,
                                   "--config",
                                   config_path,
                                   "--state-directory",
                                   dir.string(),
                                   "--socket",
                                   socket,
                                   "--set",
                                   "fusion.rate_hz=" + std::to_string(static_cast<int>(rate_hz)),
                                   "--set",
                                   "dds.domain_id=" + std::to_string(domain_id)};
  for (const std::string& set : sets) {
    args.push_back("--set");
    args.push_back(set);
  }
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  argv.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 1, log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
  posix_spawn_file_actions_adddup2(&actions, 1, 2);
  // The daemon starts with normal scheduling whatever this process runs with.
  posix_spawnattr_t attr;
  posix_spawnattr_init(&attr);
  sched_param normal{};
  posix_spawnattr_setschedpolicy(&attr, SCHED_OTHER);
  posix_spawnattr_setschedparam(&attr, &normal);
  posix_spawnattr_setflags(&attr, POSIX_SPAWN_SETSCHEDULER);
  pid_t pid = 0;
  const int spawn_rc = posix_spawn(&pid, fusiond.c_str(), &actions, &attr, argv.data(), environ);
  posix_spawnattr_destroy(&attr);
  if (spawn_rc != 0) {
    res.error = "cannot start " + fusiond;
    return res;
  }
  posix_spawn_file_actions_destroy(&actions);

  {
    dds_qos_t* qos = daemon::make_stream_reader_qos(true, 1000);
    daemon::DdsReader<imu_fusion_msg_Attitude> reader(&imu_fusion_msg_Attitude_desc, daemon::TopicNames{}.attitude(),
                                                      qos, domain_id);
    dds_delete_qos(qos);
    // Warm-up: first sample, then 3 s for the filter, DDS discovery and the page cache.
    if (reader.take(std::chrono::milliseconds(15000)) == nullptr) {
      res.error = "no attitude within 15 s (see " + log + ")";
    } else {
      const double warm_end = monotonic_s() + 3.0;
      for (int i = 0; i < 100000 && monotonic_s() < warm_end; ++i) reader.take(std::chrono::milliseconds(100));
      std::vector<double> latency_us;
      latency_us.reserve(static_cast<std::size_t>(rate_hz * seconds * 1.2));
      std::uint64_t last_cycle = 0;
      bool have_last = false;
      const double cpu0 = process_cpu_s(pid);
      const double t0 = monotonic_s();
      const double t_end = t0 + seconds;
      for (long long i = 0; i < 100'000'000 && monotonic_s() < t_end; ++i) {
        const imu_fusion_msg_Attitude* a = reader.take(std::chrono::milliseconds(200));
        if (a == nullptr) continue;
        const double now_s = monotonic_s();
        latency_us.push_back((now_s - static_cast<double>(a->stamp_monotonic_ns) * 1e-9) * 1e6);
        if (have_last && a->cycle > last_cycle + 1) res.lost += static_cast<long long>(a->cycle - last_cycle - 1);
        last_cycle = a->cycle;
        have_last = true;
        ++res.received;
      }
      const double window_s = monotonic_s() - t0;
      res.cpu_pct = 100.0 * (process_cpu_s(pid) - cpu0) / window_s;
      res.rss_mib = status_kib(pid, "VmRSS:") / 1024.0;
      res.hwm_mib = status_kib(pid, "VmHWM:") / 1024.0;
      res.lat_p50_us = quantile(latency_us, 0.5);
      res.lat_p99_us = quantile(latency_us, 0.99);
      res.lat_max_us = latency_us.empty() ? 0.0 : *std::max_element(latency_us.begin(), latency_us.end());
      try {
        const nlohmann::json status = daemon::control_request(socket, {{"v", 1}, {"cmd", "status"}}, 5000);
        const nlohmann::json& loop = status.contains("result") ? status["result"]["loop"] : status["loop"];
        res.jit_p50_us = loop.value("jitter_p50_us", 0.0);
        res.jit_p99_us = loop.value("jitter_p99_us", 0.0);
        res.jit_max_us = loop.value("jitter_max_us", 0.0);
        res.queue_drops = loop.value("queue_drops", 0LL);
        res.overruns = loop.value("overruns", 0LL);
        const double cycles = loop.value("cycles", 0.0);
        res.woken_pct = cycles > 0.0 ? 100.0 * loop.value("publisher_wakeups", 0.0) / cycles : 0.0;
        res.ok = true;
      } catch (const daemon::ControlUnavailable& e) {
        res.error = "status: " + e.message;
      } catch (const std::exception& e) {
        res.error = std::string("status: ") + e.what();
      }
    }
  }
  kill(pid, SIGTERM);
  int wstatus = 0;
  for (int i = 0; i < 100 && waitpid(pid, &wstatus, WNOHANG) == 0; ++i)
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  if (waitpid(pid, &wstatus, WNOHANG) == 0) {
    kill(pid, SIGKILL);
    waitpid(pid, &wstatus, 0);
  }
  std::error_code ec;
  if (res.ok) fs::remove_all(dir, ec);
  return res;
}

// Where the sampler and publisher threads run in one row of the table, and how the publisher
// is woken.
struct Layout {
  std::string name;  // where the threads run
  int cpu;
  std::string wake;  // sampler.publisher_wake
};
using RunsByCase = std::map<std::pair<double, std::string>, std::vector<Result>>;  // by rate and name + wake

// The medians of the repeated runs of each case.
void print_medians(RunsByCase& runs, const std::vector<double>& rates, const std::vector<Layout>& layouts, int repeat) {
  std::printf("medians of %d runs each:\n", repeat);
  for (const double rate : rates) {
    for (const Layout& layout : layouts) {
      const auto& rs = runs[{rate, layout.name + " " + layout.wake}];
      if (rs.empty()) continue;
      auto med = [&](double Result::*field) {
        std::vector<double> v;
        for (const Result& r : rs) v.push_back(r.*field);
        return quantile(v, 0.5);
      };
      std::vector<double> net;
      for (const Result& r : rs) net.push_back(r.cpu_pct - r.sim_pct);
      std::printf(
          "%8.0f %6s %11s  CPU %6.2f %%  net %6.2f %%  floor %6.2f %%  latency p50 %5.0f us p99 %6.0f us  "
          "jitter p99 %5.0f us\n",
          rate, layout.name.c_str(), layout.wake.c_str(), med(&Result::cpu_pct), quantile(net, 0.5),
          med(&Result::floor_pct), med(&Result::lat_p50_us), med(&Result::lat_p99_us), med(&Result::jit_p99_us));
    }
  }
}

// SCHED_FIFO at `priority` for this thread (0: none); says what it got.
std::string schedule_subscriber(int priority) {
  if (priority <= 0) return "normal scheduling";
  sched_param param{};
  param.sched_priority = priority;
  if (sched_setscheduler(0, SCHED_FIFO, &param) == 0) return "SCHED_FIFO " + std::to_string(priority);
  return std::string("normal scheduling (SCHED_FIFO refused: ") + std::strerror(errno) + ")";
}

void print_legend() {
  std::printf(
      "CPU_%% = the daemon's threads' time on a CPU (schedstat, exact), user and kernel, %% of one core.\n"
      "net_%% = daemon CPU − simulation CPU: what the service costs beyond the simulated chips.\n"
      "floor_%% = two bare threads doing only the sampler-to-publisher hand-off at that rate, woken\n"
      "as the wake column says: what any such service pays on this machine before doing any work.\n"
      "cpus = where the sampler and the publisher run: any (the scheduler's choice), or cpuN (both\n"
      "pinned there: sampler.cpu and sampler.publisher_cpu); the floor is measured the same way.\n"
      "wake = sampler.publisher_wake: paced (the publisher's own timer; the sampler wakes it only\n"
      "for a late record) or every_cycle (the sampler wakes it after every record).\n"
      "woken_%% = records for which the sampler woke the publisher (status loop.publisher_wakeups\n"
      "over loop.cycles, the whole run).\n");
}

}  // namespace

int main(int argc, char** argv) {
  double seconds = 20.0;
  std::vector<double> rates;
  std::string fusiond = IMU_FUSIOND_PATH;
  std::string config_path = std::string(IMU_SOURCE_DIR) + "/config/sim.yaml";
  int subscriber_priority = 20;
  int repeat = 1;
  const long cpus = sysconf(_SC_NPROCESSORS_ONLN);
  int pinned_cpu = cpus > 1 ? static_cast<int>(cpus - 1) : -1;  // the last CPU; -1: no pinned rows
  std::vector<std::string> sets;                                // --set KEY=VALUE passed on to the daemon
  std::vector<std::string> wakes = {"paced", "every_cycle"};
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    const bool has_value = i + 1 < argc;
    if (a == "--seconds" && has_value)
      seconds = std::atof(argv[++i]);
    else if (a == "--rate" && has_value)
      rates.push_back(std::atof(argv[++i]));
    else if (a == "--fusiond" && has_value)
      fusiond = argv[++i];
    else if (a == "--config" && has_value)
      config_path = argv[++i];
    else if (a == "--subscriber-priority" && has_value)
      subscriber_priority = std::atoi(argv[++i]);
    else if (a == "--set" && has_value)
      sets.push_back(argv[++i]);
    else if (a == "--repeat" && has_value)
      repeat = std::max(1, std::atoi(argv[++i]));
    else if (a == "--pinned-cpu" && has_value)
      pinned_cpu = std::atoi(argv[++i]);
    else if (a == "--wake" && has_value) {
      wakes.clear();
      std::stringstream list(argv[++i]);
      for (std::string w; std::getline(list, w, ',');) {
        if (w != "paced" && w != "every_cycle") {
          std::fprintf(stderr, "service_benchmark: --wake %s: allowed: paced, every_cycle\n", w.c_str());
          return 2;
        }
        wakes.push_back(w);
      }
      if (wakes.empty()) {
        std::fprintf(stderr, "service_benchmark: --wake needs paced and/or every_cycle\n");
        return 2;
      }
    } else {
      std::fprintf(stderr,
                   "usage: service_benchmark [--seconds S] [--rate HZ ...] [--fusiond PATH] [--config FILE] "
                   "[--subscriber-priority 0..99] [--set KEY=VALUE ...] [--repeat N] [--pinned-cpu CPU|-1] "
                   "[--wake paced,every_cycle]\n");
      return 2;
    }
  }
  if (std::getenv("CYCLONEDDS_URI") == nullptr) {
    // Loopback only, before any participant exists (the daemon inherits it).
    setenv("CYCLONEDDS_URI", ("file://" + std::string(IMU_SOURCE_DIR) + "/config/cyclonedds-loopback.xml").c_str(), 1);
  }
  const daemon::Config config = daemon::load_config(config_path);
  if (rates.empty()) {
    // The bus budget: the highest rate the daemon accepts for this board (check_service_config).
    rates = {100.0, std::floor(daemon::bus_cycle_budget(config).max_rate_hz)};
  }
  // Before any participant exists: Cyclone's threads inherit this thread's policy.
  const std::string subscriber_scheduling = schedule_subscriber(subscriber_priority);
  std::printf("service_benchmark: %s on %s, %.0f s per rate, 4 simulated MPU-9250 at 400 kHz, subscriber %s\n",
              fusiond.c_str(), config_path.c_str(), seconds, subscriber_scheduling.c_str());
  std::printf("%8s %6s %11s %8s %8s %9s %8s %8s %9s | %9s %9s %9s | %9s %9s %9s | %8s %6s %6s %6s\n", "rate_Hz", "cpus",
              "wake", "CPU_%", "sim_%", "net_%", "floor_%", "woken_%", "RSS_MiB", "lat_p50", "lat_p99", "lat_max",
              "jit_p50", "jit_p99", "jit_max", "received", "lost", "drops", "ovrun");
  int failures = 0;
  int domain = 120;
  // Each rate as configured (threads anywhere) and, with --pinned-cpu, with the sampler and the
  // publisher on one CPU (sampler.cpu = sampler.publisher_cpu); --repeat alternates the two so
  // that both see the same machine, and the medians close the table.
  std::vector<Layout> layouts;
  for (const std::string& wake : wakes) {
    layouts.push_back({"any", -1, wake});
    if (pinned_cpu >= 0) layouts.push_back({"cpu" + std::to_string(pinned_cpu), pinned_cpu, wake});
  }
  RunsByCase runs;
  for (const double rate : rates) {
    const double sim_pct = 100.0 * simulation_cpu_fraction(config, rate);
    for (int k = 0; k < repeat; ++k) {
      for (std::size_t j = 0; j < layouts.size(); ++j) {
        const Layout& layout = layouts[(j + static_cast<std::size_t>(k)) % layouts.size()];
        std::vector<std::string> run_sets = sets;
        run_sets.push_back("sampler.publisher_wake=" + layout.wake);
        if (layout.cpu >= 0) {
          run_sets.push_back("sampler.cpu=" + std::to_string(layout.cpu));
          run_sets.push_back("sampler.publisher_cpu=" + std::to_string(layout.cpu));
        }
        Result r = measure(fusiond, config_path, run_sets, rate, seconds, domain++);
        if (domain > 139) domain = 120;
        r.sim_pct = sim_pct;
        r.floor_pct = 100.0 * handoff_floor_fraction(rate, std::min(seconds, 10.0), layout.cpu, layout.wake == "paced");
        if (!r.ok) {
          std::printf("%8.0f %6s %11s  FAILED: %s\n", rate, layout.name.c_str(), layout.wake.c_str(), r.error.c_str());
          ++failures;
          continue;
        }
        std::printf(
            "%8.0f %6s %11s %8.2f %8.2f %9.2f %8.2f %8.1f %9.1f | %7.0fus %7.0fus %7.0fus | %7.0fus %7.0fus "
            "%7.0fus | %8lld %6lld %6lld %6lld\n",
            r.rate_hz, layout.name.c_str(), layout.wake.c_str(), r.cpu_pct, r.sim_pct, r.cpu_pct - r.sim_pct,
            r.floor_pct, r.woken_pct, r.rss_mib, r.lat_p50_us, r.lat_p99_us, r.lat_max_us, r.jit_p50_us, r.jit_p99_us,
            r.jit_max_us, r.received, r.lost, r.queue_drops, r.overruns);
        std::fflush(stdout);
        runs[{rate, layout.name + " " + layout.wake}].push_back(r);
      }
    }
  }
  if (repeat > 1) print_medians(runs, rates, layouts, repeat);
  print_legend();
  return failures == 0 ? 0 : 1;
}
