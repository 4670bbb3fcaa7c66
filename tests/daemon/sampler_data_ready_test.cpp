// The sampling thread in data-ready mode: paced by the MPU-9250's INT edges (through the
// GpioEdgeInput libgpiod implements on hardware), and on the timer when the line goes dead.
// Real threads and real time on the simulated board; bounds are loose for a loaded machine.
#include <gtest/gtest.h>

#include <chrono>
#include <condition_variable>
#include <deque>
#include <memory>
#include <mutex>
#include <thread>
#include <vector>

#include "daemon/accounting_bus.hpp"
#include "daemon/config.hpp"
#include "daemon/sampler.hpp"
#include "daemon/service.hpp"
#include "fusion/board_estimator.hpp"
#include "hal/clock.hpp"
#include "hal/gpio_line.hpp"
#include "hal/imu_array_reader.hpp"
#include "hal/sim/board_physics.hpp"
#include "hal/sim/simulated_board.hpp"
#include "hal/sleeper.hpp"
#include "hal/tca9548a.hpp"

namespace imu::daemon {
namespace {

using namespace std::chrono_literals;

// An INT line another thread drives: wait_edge blocks until an edge or the timeout.
class ThreadedEdgeLine final : public hal::GpioEdgeInput {
 public:
  void pulse() {
    {
      std::lock_guard<std::mutex> lock(mutex_);
      pending_.push_back(hal::GpioEdgeEvent{});
    }
    cv_.notify_one();
  }
  std::error_code wait_edge(std::chrono::nanoseconds timeout, hal::GpioEdgeEvent& event) override {
    std::unique_lock<std::mutex> lock(mutex_);
    if (!cv_.wait_for(lock, timeout, [&] { return !pending_.empty(); }))
      return std::make_error_code(std::errc::timed_out);
    event = pending_.front();
    pending_.pop_front();
    return {};
  }

 private:
  std::mutex mutex_;
  std::condition_variable cv_;
  std::deque<hal::GpioEdgeEvent> pending_;
};

class DataReadyRig {
 public:
  explicit DataReadyRig(hal::GpioEdgeInput* line) {
    config_ = load_config(std::string(std::getenv("IMU_SOURCE_DIR")) + "/config/sim.yaml");
    physics_ = std::make_unique<hal::sim::BoardPhysics>(simulation_params(config_));
    board_ = std::make_unique<hal::sim::SimulatedBoard>(hal::sim::thesis_board_wiring(), *physics_, clock_,
                                                        hal::kFastModeHz);
    bus_ = std::make_unique<AccountingBus>(board_->bus(), hal::kFastModeHz);
    mux_ = std::make_unique<hal::Tca9548a>(*bus_, hal::Tca9548a::kDefaultAddress, &board_->mux_reset_line());
    reader_ = std::make_unique<hal::ImuArrayReader>(
        *bus_, mux_.get(), hal::thesis_board_sensors(chip_config_from(config_.board.sensors[0], 100.0)));
    for (const auto& r : reader_->initialise(sleeper_)) EXPECT_FALSE(r.error) << r.error.message();
    estimator_ = std::make_unique<fusion::BoardEstimator>(estimator_params_from_config(config_));
    SamplerOptions options;
    options.rate_hz = 100.0;
    options.data_ready = line;
    sampler_ = std::make_unique<Sampler>(*reader_, *bus_, *estimator_, clock_, sleeper_, options);
  }
  Sampler& sampler() { return *sampler_; }
  // Takes every record the sampler handed over; returns how many.
  int drain() {
    CycleRecord r;
    int n = 0;
    while (sampler_->records().try_pop(r)) ++n;
    return n;
  }

 private:
  Config config_;
  hal::MonotonicClock clock_;
  hal::ThreadSleeper sleeper_;
  std::unique_ptr<hal::sim::BoardPhysics> physics_;
  std::unique_ptr<hal::sim::SimulatedBoard> board_;
  std::unique_ptr<AccountingBus> bus_;
  std::unique_ptr<hal::Tca9548a> mux_;
  std::unique_ptr<hal::ImuArrayReader> reader_;
  std::unique_ptr<fusion::BoardEstimator> estimator_;
  std::unique_ptr<Sampler> sampler_;
};

TEST(SamplerDataReady, EdgesPaceTheLoopNotTheTimer) {
  // Edges at 80 Hz while the configured rate is 100 Hz: one cycle per edge, so about 80 a
  // second instead of the timer's 100.
  ThreadedEdgeLine line;
  DataReadyRig rig(&line);
  rig.sampler().start();
  constexpr int kEdges = 80;
  int records = 0;
  for (int i = 0; i < kEdges; ++i) {
    std::this_thread::sleep_for(12500us);
    line.pulse();
    records += rig.drain();
  }
  std::this_thread::sleep_for(5ms);
  rig.sampler().stop();
  records += rig.drain();
  const auto missed = static_cast<int>(rig.sampler().missed_data_ready_edges());
  const auto cycles = static_cast<int>(rig.sampler().progress());
  // Every cycle is either an edge's or a timer fallback; the edges were all taken.
  EXPECT_GE(cycles - missed, kEdges - 2) << "cycles " << cycles << ", missed " << missed;
  EXPECT_LE(cycles - missed, kEdges + 1);
  // A 12.5 ms edge period is inside the 15 ms wait: the timer took over rarely, if at all.
  EXPECT_LE(missed, kEdges / 4) << "cycles " << cycles;
  EXPECT_GE(records, cycles - 2);  // nothing lost on the way to the publisher
}

TEST(SamplerDataReady, ADeadLineFallsBackToTheTimersPaceWithoutOverruns) {
  ThreadedEdgeLine line;  // never pulsed
  DataReadyRig rig(&line);
  rig.sampler().start();
  std::this_thread::sleep_for(1000ms);
  rig.sampler().stop();
  const auto cycles = static_cast<double>(rig.sampler().progress());
  // ~100 cycles in 1 s at the timer's pace (each half a period late); a loaded machine may
  // lose some, never half.
  EXPECT_GE(cycles, 60.0);
  EXPECT_LE(cycles, 105.0);
  EXPECT_GE(static_cast<double>(rig.sampler().missed_data_ready_edges()), cycles - 1.0);
  EXPECT_LE(rig.drain(), 1000);
}

}  // namespace
}  // namespace imu::daemon
