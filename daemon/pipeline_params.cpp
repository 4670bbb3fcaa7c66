#include "daemon/pipeline_params.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "daemon/sim_config.hpp"
#include "fusion/rotation.hpp"
#include "hal/bus_timing.hpp"
#include "hal/mpu9250_registers.hpp"

namespace imu::daemon {
namespace {

hal::DlpfBandwidth dlpf_from_hz(int hz) {
  switch (hz) {
    case 250: return hal::DlpfBandwidth::hz250;
    case 184: return hal::DlpfBandwidth::hz184;
    case 92: return hal::DlpfBandwidth::hz92;
    case 41: return hal::DlpfBandwidth::hz41;
    case 20: return hal::DlpfBandwidth::hz20;
    case 10: return hal::DlpfBandwidth::hz10;
    default: return hal::DlpfBandwidth::hz5;
  }
}

// The combined reading's age: the sensors' common age, or their mean should they differ.
class CombinedAge {
 public:
  void add(double age_s) {
    equal_ = equal_ && (n_ == 0 || age_s == first_s_);
    if (n_ == 0) first_s_ = age_s;
    sum_s_ += age_s;
    ++n_;
  }
  double value_s() const { return n_ == 0 ? 0.0 : equal_ ? first_s_ : sum_s_ / n_; }

 private:
  double sum_s_ = 0.0;
  double first_s_ = 0.0;
  bool equal_ = true;
  int n_ = 0;
};

}  // namespace

SensorTiming resolved_timing(const Config& config, int sensor) {
  const SensorConfig& s = config.board.sensors.at(static_cast<std::size_t>(sensor));
  const TimingConfig& board = config.board.timing;
  const bool simulated = config.board.kind == BoardKind::simulated;
  // Simulated chips with sim.chip_timing instantaneous latch the truth of the latch instant: no
  // DLPF delay. With datasheet timing they delay as a real chip does.
  const bool no_dlpf_delay = simulated && config.sim.params().chip_timing == hal::sim::ChipTiming::instantaneous;
  const hal::Mpu9250Config chip = chip_config_from(s, config.fusion.rate_hz);
  // A real AK8963 runs free at 100 Hz and is read at instants unrelated to its own: half a
  // period on average, plus its conversion and the read (the EKF's default, close to what
  // BROAD's IMU shows). The simulated chips measure the truth of the instant a measurement
  // completes, so half a period is their whole age.
  const double implied_mag_age_s =
      simulated ? 0.5 / hal::ak8963::kModeContinuous2Hz : fusion::AttitudeEkfMagParams{}.age_s;
  // The data registers hold the newest output sample. Read at instants unrelated to the chip's
  // output clock, a reading is on average half an output period old on top of its filter's
  // delay (0.5 ms at the 1 kHz the sampler sets); the data-ready reference is read as its
  // sample appears.
  const bool read_at_its_edge = paces_the_loop(config, static_cast<std::size_t>(sensor));
  const double hold_period_s = read_at_its_edge ? 0.0 : 1.0 / hal::output_data_rate_hz(chip);
  const double hold_age_s = 0.5 * hold_period_s;
  // The sensor's own key, else the board's.
  const auto written = [](const std::optional<double>& own, const std::optional<double>& on_board) {
    return own ? own : on_board;
  };
  const std::optional<double> gyro_delay_s = written(s.timing.gyro_delay_s, board.gyro_delay_s);
  SensorTiming t;
  t.gyro_delay_s = gyro_delay_s.value_or((no_dlpf_delay ? 0.0 : hal::gyro_group_delay_s(chip)) + hold_age_s);
  t.gyro_time_sigma_s = gyro_delay_s ? 0.0 : hold_period_s / std::sqrt(12.0);
  t.accel_delay_s = written(s.timing.accel_delay_s, board.accel_delay_s)
                        .value_or((no_dlpf_delay ? 0.0 : hal::accel_group_delay_s(chip)) + hold_age_s);
  t.mag_age_s = written(s.timing.mag_age_s, board.mag_age_s).value_or(implied_mag_age_s);
  return t;
}

hal::Mpu9250Config chip_config_from(const SensorConfig& sensor, double rate_hz, bool paced_by_data_ready) {
  hal::Mpu9250Config chip;
  chip.gyro_range_dps = sensor.gyro_range_dps;
  chip.accel_range_g = sensor.accel_range_g;
  chip.dlpf = dlpf_from_hz(sensor.dlpf_hz);
  chip.magnetometer = sensor.magnetometer;
  // On the timer, and every sensor but the reference when paced by data-ready: 1 kHz output
  // data rate (divider 0) whatever the loop rate, so every read finds a sample younger than
  // 1 ms. The reference paced by data-ready: the chip's rate is the loop's (one edge a
  // cycle), which validate() has checked is 1 kHz / (1 + divider).
  chip.sample_rate_divider =
      paced_by_data_ready ? static_cast<std::uint8_t>(std::lround(hal::mpu9250::kDlpfInternalRateHz / rate_hz) - 1) : 0;
  return chip;
}

// The chip settings of sensor k under data-ready pacing (docs/design/data-ready.md): the
// reference paces; every chip's INT pin is set as wired; a chip whose interrupt is enabled
// also reads INT_STATUS with each burst (new or repeated sample).
static hal::Mpu9250Config paced_chip_config(const Config& config, std::size_t k) {
  const DataReadyGpioConfig& drdy = config.board.data_ready_gpio;
  hal::Mpu9250Config chip = chip_config_from(config.board.sensors[k], config.fusion.rate_hz, paces_the_loop(config, k));
  chip.int_drive = drdy.drive == IntDrive::open_drain ? hal::IntPinDrive::open_drain : hal::IntPinDrive::push_pull;
  chip.int_polarity =
      drdy.polarity == IntPolarity::active_low ? hal::IntPinPolarity::active_low : hal::IntPinPolarity::active_high;
  chip.data_ready_interrupt = reads_int_status(config, k);
  return chip;
}

SamplerOptions sampler_options_from_config(const Config& config) {
  SamplerOptions options;
  options.rate_hz = config.fusion.rate_hz;
  options.realtime = {config.sampler.realtime_priority, config.sampler.lock_memory, config.sampler.cpu};
  const FaultDetectionConfig& fd = config.fusion.fault_detection;
  options.error_limit = fd.error_limit;
  options.frozen_read_limit = fd.frozen_read_limit;
  options.retry_period_s = fd.retry_period_s;
  options.retry_max_s = fd.retry_max_s;
  options.retry_stable_s = fd.retry_stable_s;
  options.ring_every_cycle = config.sampler.publisher_wake == PublisherWake::every_cycle;
  options.data_ready_sensor = config.board.data_ready_gpio.sensor;
  return options;
}

fusion::BoardEstimatorParams estimator_params_from_config(const Config& config) {
  fusion::BoardEstimatorParams p;
  const auto& f = config.fusion;
  const int n = static_cast<int>(config.board.sensors.size());
  p.array.sensor_count = n;
  CombinedAge gyro_delay, accel_delay, mag_age;
  for (int k = 0; k < n; ++k) {
    const SensorConfig& s = config.board.sensors[static_cast<std::size_t>(k)];
    const auto ku = static_cast<std::size_t>(k);
    p.array.geometry[ku].position_m = position_m(s);
    p.array.geometry[ku].R_board_from_sensor = R_board_from_sensor(s);
    p.array.range[ku].gyro_range_radps = fusion::deg_to_rad(s.gyro_range_dps);
    p.array.range[ku].accel_range_mps2 = s.accel_range_g * fusion::kStandardGravity_mps2;
    const hal::Mpu9250Config chip = chip_config_from(s, f.rate_hz);
    const SensorTiming timing = resolved_timing(config, k);
    gyro_delay.add(timing.gyro_delay_s);
    p.array.gyro_time_var_s2[ku] = timing.gyro_time_sigma_s * timing.gyro_time_sigma_s;
    accel_delay.add(timing.accel_delay_s);
    mag_age.add(timing.mag_age_s);
    const double gyro_density = s.noise.gyro_noise_density_dps_rthz.value_or(f.gyro_noise_density_dps_rthz);
    const double accel_density = s.noise.accel_noise_density_ug_rthz.value_or(f.accel_noise_density_ug_rthz);
    const double mag_noise = s.noise.mag_noise_uT.value_or(f.mag_noise_uT);
    // The noise a sample carries is set by the chip's low-pass, capped by what the loop's
    // sampling can see (Nyquist of the read rate).
    const double nyquist = 0.5 * f.rate_hz;
    p.array.noise[ku] = fusion::sensor_noise_from_density(gyro_density, accel_density, mag_noise,
                                                          std::min(hal::gyro_bandwidth_hz(chip), nyquist),
                                                          std::min(hal::accel_bandwidth_hz(chip), nyquist));
  }
  const auto& fd = f.fault_detection;
  p.array.gyro.tolerance = fusion::deg_to_rad(fd.gyro_tolerance_dps);
  p.array.accel.tolerance = fd.accel_tolerance_mps2;
  p.array.mag.tolerance = fd.mag_tolerance_uT;
  p.array.gyro.stuck_sample_count = p.array.accel.stuck_sample_count = fd.stuck_sample_count;
  p.array.recovery_time_s = fd.recovery_time_s;
  constexpr double kNever = std::numeric_limits<double>::infinity();  // a threshold never crossed
  if (!fd.enabled) {
    // No vote: every sensor that delivers is fused (a dead one still drops out as missing).
    for (fusion::ChannelParams* c : {&p.array.gyro, &p.array.accel, &p.array.mag}) {
      c->reject_chi2 = kNever;
      c->step_chi2 = kNever;
      c->stuck_sample_count = std::numeric_limits<int>::max();
    }
  }

  p.ekf.world_frame = f.world_frame;
  // How old the combined readings are (resolved_timing(): board.timing, or the chips' implied
  // figures).
  p.ekf.gyro.delay_s = gyro_delay.value_s();
  p.ekf.accel.delay_s = accel_delay.value_s();
  if (n > 0) p.ekf.mag.age_s = mag_age.value_s();
  p.ekf.mag.age_sigma_s = f.mag_age_sigma_s;
  p.ekf.accel.delay_sigma_s = f.accel_delay_sigma_s;
  p.ekf.mag.skip_repeated = f.mag_skip_repeated;
  p.ekf.mag.dip_corrects_tilt = f.mag_dip_corrects_tilt;
  p.ekf.accel.bias_residual_mps2 = f.accel_bias_residual_mps2;
  p.ekf.mag.heading_residual_rad = fusion::deg_to_rad(f.mag_heading_residual_deg);
  p.ekf.bounded.velocity_sigma_mps = f.bounded_velocity_sigma_mps;
  p.ekf.bounded.position_sigma_m = f.bounded_position_sigma_m;
  p.ekf.gyro.bias_random_walk_radps_rts = fusion::deg_to_rad(f.gyro_bias_random_walk_dps_rts);
  p.ekf.gyro.bias_initial_sigma_radps = fusion::deg_to_rad(f.gyro_bias_initial_sigma_dps);
  p.ekf.gyro.rotation_noise_rad_rtrad = f.gyro_rotation_noise_rad_rtrad;
  p.ekf.gyro.scale_residual = f.gyro_scale_residual;
  p.ekf.use_magnetometer = f.use_magnetometer;
  const MagneticRejectionConfig& mr = f.magnetic_rejection;
  p.ekf.mag.norm_tolerance = mr.enabled ? mr.norm_tolerance_percent / 100.0 : kNever;
  p.ekf.mag.dip_tolerance_rad = mr.enabled ? fusion::deg_to_rad(mr.dip_tolerance_deg) : kNever;
  p.ekf.mag.min_undisturbed_time_s = mr.min_undisturbed_time_s;
  p.ekf.mag.max_rejection_time_s = mr.max_rejection_time_s;
  p.ekf.mag.offset.window_s = mr.enabled ? mr.offset_window_s : 0.0;
  if (!mr.enabled) p.ekf.mag.gate_chi2 = kNever;
  const AccelRejectionConfig& ar = f.accel_rejection;
  p.ekf.accel.norm_tolerance_mps2 = ar.enabled ? ar.norm_tolerance_mps2 : kNever;
  if (!ar.enabled) p.ekf.accel.gate_chi2 = kNever;
  p.ekf.accel.max_rejection_time_s = ar.max_rejection_time_s;
  const RestDetectionConfig& rd = f.rest_detection;
  p.ekf.rest.gyro_threshold_radps = fusion::deg_to_rad(rd.gyro_threshold_dps);
  p.ekf.rest.accel_threshold_mps2 = rd.accel_threshold_mps2;
  p.ekf.rest.min_duration_s = rd.enabled ? rd.min_duration_s : kNever;
  // Last, as it derives the bounded filter's parameters from all of the above.
  switch (f.motion_model) {
    case MotionModel::free: break;
    case MotionModel::bounded: p.ekf = fusion::bounded_motion_params(p.ekf); break;
    case MotionModel::automatic:
      p.switch_motion_model = true;
      p.motion_switching.travel_sigma = f.travel_sigma;
      p.motion_switching.travel_hold_s = f.travel_hold_s;
      p.motion_switching.travel_replay_s = f.travel_replay_s;
      // Two windows at the loop's rate, and some room for its jitter.
      p.motion_switching.free_replay_capacity =
          static_cast<int>(std::ceil(2.0 * f.travel_replay_s * f.rate_hz * 1.05)) + 16;
      break;
  }
  return p;
}

std::vector<hal::ArraySensorConfig> array_sensor_configs(const Config& config) {
  std::vector<hal::ArraySensorConfig> sensors;
  for (const SensorConfig& s : config.board.sensors) {
    hal::ArraySensorConfig a;
    a.name = s.name;
    a.mux_channel = config.board.mux.enabled ? s.mux_channel : -1;
    a.address = static_cast<std::uint16_t>(s.address);
    a.chip = config.sampler.data_ready_mode ? paced_chip_config(config, sensors.size())
                                            : chip_config_from(s, config.fusion.rate_hz, false);
    sensors.push_back(a);
  }
  return sensors;
}

}  // namespace imu::daemon
