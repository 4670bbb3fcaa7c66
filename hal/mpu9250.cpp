#include "hal/mpu9250.hpp"

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstring>
#include <span>

#include "fusion/rotation.hpp"
#include "hal/bus_timing.hpp"
#include "hal/mpu9250_registers.hpp"

namespace imu::hal {

namespace reg = mpu9250;
namespace ak = ak8963;

static_assert(kAccelTempGyroBurstBytes == 14 && kMagnetometerBurstBytes == 8,
              "the read sequence in bus_timing.hpp must match the driver");

const char* to_string(ChipKind kind) {
  switch (kind) {
    case ChipKind::unknown: return "unknown";
    case ChipKind::mpu6500: return "MPU-6500";
    case ChipKind::mpu9250: return "MPU-9250";
    case ChipKind::mpu9255: return "MPU-9255";
    case ChipKind::mpu6515: return "MPU-6515";
    case ChipKind::variant75: return "MPU-925x variant (WHO_AM_I 0x75)";
    case ChipKind::mpu6880: return "MPU-6880";
  }
  return "unknown";
}

ChipKind chip_kind_from_who_am_i(std::uint8_t who_am_i) {
  switch (who_am_i) {
    case reg::kWhoAmIMpu6500: return ChipKind::mpu6500;
    case reg::kWhoAmIMpu9250: return ChipKind::mpu9250;
    case reg::kWhoAmIMpu9255: return ChipKind::mpu9255;
    case reg::kWhoAmIMpu6515: return ChipKind::mpu6515;
    case reg::kWhoAmIVariant75: return ChipKind::variant75;
    case reg::kWhoAmIMpu6880: return ChipKind::mpu6880;
    default: return ChipKind::unknown;
  }
}

const char* variant_warning(ChipKind kind) {
  switch (kind) {
    case ChipKind::mpu6500:
      return "WHO_AM_I 0x70: an MPU-6500, accelerometer and gyroscope only (no AK8963); run without magnetometer";
    case ChipKind::mpu6515:
      return "WHO_AM_I 0x74: an MPU-6515, accelerometer and gyroscope only (no AK8963); run without magnetometer";
    case ChipKind::mpu6880:
      return "WHO_AM_I 0x78: an MPU-6880, accelerometer and gyroscope only (no AK8963); run without magnetometer";
    case ChipKind::variant75:
      return "WHO_AM_I 0x75: not a documented MPU-9250 value (boards sold as MPU-9250 carry it); run as an "
             "MPU-9250, its AK8963 is often absent";
    default: return nullptr;
  }
}

const char* to_string(MagnetometerState state) {
  switch (state) {
    case MagnetometerState::off: return "off (not requested)";
    case MagnetometerState::active: return "active";
    case MagnetometerState::not_in_chip: return "none in this chip";
    case MagnetometerState::absent: return "absent (nothing answers at 0x0C)";
    case MagnetometerState::wrong_id: return "refused (WIA is not 0x48: not an AK8963)";
    case MagnetometerState::bad_fuse_rom: return "refused (fuse ROM ASA 0x00 or 0xFF: no valid sensitivity)";
    case MagnetometerState::failed: return "failed to initialise";
  }
  return "unknown";
}

std::error_code validate(const Mpu9250Config& config) {
  if (reg::gyro_fs_sel(config.gyro_range_dps) < 0) return errno_error(EINVAL);
  if (reg::accel_fs_sel(config.accel_range_g) < 0) return errno_error(EINVAL);
  if (static_cast<unsigned>(config.dlpf) > 6U) return errno_error(EINVAL);
  if (!(config.reset_timeout_s >= 0.0) || !(config.reset_poll_s > 0.0) || !(config.wake_settle_s >= 0.0) ||
      !(config.gyro_startup_s >= 0.0) || !(config.mag_mode_wait_s >= 0.0)) {
    return errno_error(EINVAL);
  }
  return {};
}

double output_data_rate_hz(const Mpu9250Config& config) {
  if (config.dlpf == DlpfBandwidth::hz250) return 8000.0;  // DLPF_CFG 0: divider bypassed
  return reg::kDlpfInternalRateHz / (1.0 + static_cast<double>(config.sample_rate_divider));
}

double gyro_bandwidth_hz(const Mpu9250Config& config) {
  return reg::kGyroDlpfBandwidthHz[static_cast<unsigned>(config.dlpf) & 7U];
}

double gyro_group_delay_s(const Mpu9250Config& config) {
  return reg::kGyroDlpfDelayS[static_cast<unsigned>(config.dlpf) & 7U];
}

double accel_bandwidth_hz(const Mpu9250Config& config) {
  return reg::kAccelDlpfBandwidthHz[static_cast<unsigned>(config.dlpf) & 7U];
}

double accel_group_delay_s(const Mpu9250Config& config) {
  // Per A_DLPF_CFG 0..7 (bandwidths 218.1, 218.1, 99, 44.8, 21.2, 10.2, 5.05, 420 Hz).
  static constexpr double kAccelDlpfDelayS[8] = {1.88e-3, 1.88e-3,  2.88e-3,  4.88e-3,
                                                 8.87e-3, 16.83e-3, 32.48e-3, 1.38e-3};
  return kAccelDlpfDelayS[static_cast<unsigned>(config.dlpf) & 7U];
}

std::int16_t Mpu9250::be16(const std::uint8_t* bytes) {
  return static_cast<std::int16_t>(static_cast<std::uint16_t>((bytes[0] << 8) | bytes[1]));
}

std::int16_t Mpu9250::le16(const std::uint8_t* bytes) {
  return static_cast<std::int16_t>(static_cast<std::uint16_t>((bytes[1] << 8) | bytes[0]));
}

Mpu9250::Mpu9250(I2cBus& bus, std::uint16_t address) : bus_(bus), address_(address) {}

std::error_code Mpu9250::probe(ChipKind& kind, std::uint8_t* who_am_i) {
  kind = ChipKind::unknown;
  std::uint8_t value = 0;
  if (const std::error_code ec = read_register(bus_, address_, reg::kWhoAmI, value)) return ec;
  if (who_am_i != nullptr) *who_am_i = value;
  who_am_i_ = value;
  kind = chip_kind_from_who_am_i(value);
  return kind == ChipKind::unknown ? errno_error(ENODEV) : std::error_code{};
}

std::error_code Mpu9250::initialise(const Mpu9250Config& config, Sleeper& sleeper) {
  // The phased initialisation on a virtual timeline: each wait is a real sleep here. Bounded:
  // the reset is polled at most reset_timeout_s / reset_poll_s times, the rest takes 3 steps.
  double t_s = 0.0;
  std::error_code ec = begin_initialise(config, t_s);
  if (ec) return ec;
  const double polls = std::ceil(config.reset_timeout_s / config.reset_poll_s);
  const int max_steps = 8 + static_cast<int>(std::min(polls, 1e5));
  for (int step = 0; step < max_steps; ++step) {
    sleeper.sleep_for(init_due_s_ - t_s);
    t_s = init_due_s_;
    ec = continue_initialise(t_s, sleeper);
    if (ec != std::errc::operation_in_progress) return ec;
  }
  init_phase_ = InitPhase::idle;
  return errno_error(ETIMEDOUT);
}

std::error_code Mpu9250::begin_initialise(const Mpu9250Config& config, double now_s) {
  initialised_ = false;
  mag_active_ = false;
  mag_error_.clear();
  mag_state_ = MagnetometerState::off;
  mag_wia_ = 0;
  restart_burst_comparison();
  init_phase_ = InitPhase::idle;
  if (const std::error_code ec = validate(config)) return ec;
  config_ = config;

  ChipKind kind = ChipKind::unknown;
  if (const std::error_code ec = probe(kind)) return ec;
  chip_ = kind;

  // Reset every register, then poll until the chip answers again with the reset done.
  if (const std::error_code ec = write_register(bus_, address_, reg::kPwrMgmt1, reg::kPwrMgmt1HReset)) {
    return ec;
  }
  init_phase_ = InitPhase::resetting;
  init_due_s_ = now_s + std::min(config.reset_poll_s, config.reset_timeout_s);
  reset_deadline_s_ = now_s + config.reset_timeout_s;
  return {};
}

std::error_code Mpu9250::write_configuration(double now_s) {
  const Mpu9250Config& config = config_;
  const auto gyro_fs = static_cast<unsigned>(reg::gyro_fs_sel(config.gyro_range_dps));
  const auto accel_fs = static_cast<unsigned>(reg::accel_fs_sel(config.accel_range_g));
  const auto dlpf_cfg = static_cast<std::uint8_t>(config.dlpf);
  // Registers 0x19..0x1D in order: SMPLRT_DIV, CONFIG, GYRO_CONFIG, ACCEL_CONFIG, ACCEL_CONFIG2.
  const std::uint8_t wanted[5] = {
      config.sample_rate_divider,
      dlpf_cfg,                                                       // FIFO off, no FSYNC
      static_cast<std::uint8_t>(gyro_fs << reg::kGyroConfigFsShift),  // FCHOICE_B = 00: DLPF on
      static_cast<std::uint8_t>(accel_fs << reg::kAccelConfigFsShift),
      dlpf_cfg,  // ACCEL_FCHOICE_B = 0
  };
  // INT: a 50 us pulse per sample (LATCH_INT_EN 0), INT_STATUS cleared by reading it.
  int_pin_cfg_ =
      static_cast<std::uint8_t>((config.int_drive == IntPinDrive::open_drain ? reg::kIntPinCfgOpen : 0U) |
                                (config.int_polarity == IntPinPolarity::active_low ? reg::kIntPinCfgActl : 0U));
  const std::uint8_t int_enable = config.data_ready_interrupt ? reg::kIntEnableRawRdy : 0;
  const std::uint8_t writes[][2] = {
      {reg::kPwrMgmt2, 0x00},  // every axis on
      {reg::kSmplrtDiv, wanted[0]},   {reg::kConfig, wanted[1]},       {reg::kGyroConfig, wanted[2]},
      {reg::kAccelConfig, wanted[3]}, {reg::kAccelConfig2, wanted[4]}, {reg::kIntPinCfg, int_pin_cfg_},
      {reg::kIntEnable, int_enable},
  };
  for (const auto& w : writes) {
    if (const std::error_code ec = write_register(bus_, address_, w[0], w[1])) return ec;
  }
  // Read back: catches a write lost on the bus (or dropped by a chip not yet settled).
  std::uint8_t readback[5] = {};
  if (const std::error_code ec = read_registers(bus_, address_, reg::kSmplrtDiv, readback)) return ec;
  if (std::memcmp(readback, wanted, sizeof wanted) != 0) return errno_error(EIO);
  std::uint8_t pin[2] = {};
  if (const std::error_code ec = read_registers(bus_, address_, reg::kIntPinCfg, pin)) return ec;
  if (pin[0] != int_pin_cfg_ || pin[1] != int_enable) return errno_error(EIO);
  std::memcpy(wanted_config_.data(), wanted, sizeof wanted);
  std::uint8_t pwr = 0;
  if (const std::error_code ec = read_register(bus_, address_, reg::kPwrMgmt1, pwr)) return ec;
  if ((pwr & (reg::kPwrMgmt1Sleep | reg::kPwrMgmt1ClkselMask)) != reg::kPwrMgmt1ClkselPll) {
    return errno_error(EIO);
  }
  gyro_radps_per_lsb_ = fusion::deg_to_rad(1.0) / reg::kGyroLsbPerDps[gyro_fs];
  accel_mps2_per_lsb_ = fusion::kStandardGravity_mps2 / reg::kAccelLsbPerG[accel_fs];
  init_phase_ = InitPhase::starting_gyro;  // samples before the gyro's start-up are not used
  init_due_s_ = now_s + config.gyro_startup_s;
  return errno_error(EINPROGRESS);
}

std::error_code Mpu9250::continue_initialise(double now_s, Sleeper& sleeper) {
  if (init_phase_ == InitPhase::idle) return initialised_ ? std::error_code{} : errno_error(ENODEV);
  if (now_s < init_due_s_) return errno_error(EINPROGRESS);
  const Mpu9250Config& config = config_;
  const InitPhase phase = init_phase_;
  init_phase_ = InitPhase::idle;  // any failure below ends the attempt
  if (phase == InitPhase::resetting) {
    // Silent (NACK) while resetting; H_RESET reads 1 until the reset is done.
    std::uint8_t pwr = 0;
    const std::error_code ec = read_register(bus_, address_, reg::kPwrMgmt1, pwr);
    const bool nack = ec == std::errc::no_such_device_or_address || ec.value() == EREMOTEIO;
    if ((ec && !nack)) return ec;
    if (nack || (pwr & reg::kPwrMgmt1HReset) != 0) {
      if (now_s >= reset_deadline_s_) return errno_error(ETIMEDOUT);
      init_phase_ = InitPhase::resetting;
      init_due_s_ = std::min(now_s + config.reset_poll_s, reset_deadline_s_);
      return errno_error(EINPROGRESS);
    }
    // Wake (a chip of the family may come up asleep) on the PLL, then let it settle.
    if (const std::error_code w = write_register(bus_, address_, reg::kPwrMgmt1, reg::kPwrMgmt1ClkselPll)) return w;
    init_phase_ = InitPhase::settling;
    init_due_s_ = now_s + config.wake_settle_s;
    return errno_error(EINPROGRESS);
  }
  if (phase == InitPhase::settling) return write_configuration(now_s);
  // starting_gyro: done
  initialised_ = true;
  if (config.magnetometer && has_magnetometer(chip_)) {
    mag_error_ = init_magnetometer(sleeper);
    mag_active_ = !mag_error_;
    if (mag_active_) mag_state_ = MagnetometerState::active;
  } else if (config.magnetometer) {
    mag_error_ = errno_error(ENODEV);  // an MPU-6500 has no AK8963 die
    mag_state_ = MagnetometerState::not_in_chip;
  }
  return {};
}

std::error_code Mpu9250::init_magnetometer(Sleeper& sleeper) {
  mag_state_ = MagnetometerState::failed;
  // The AK8963 hangs off the MPU's auxiliary bus: with the internal I2C master off and
  // bypass on, it appears on this bus segment at 0x0C.
  if (const std::error_code ec = write_register(bus_, address_, reg::kUserCtrl, 0x00)) return ec;
  const auto bypass = static_cast<std::uint8_t>(int_pin_cfg_ | reg::kIntPinCfgBypassEn);
  if (const std::error_code ec = write_register(bus_, address_, reg::kIntPinCfg, bypass)) return ec;
  std::uint8_t wia = 0;
  if (const std::error_code ec = read_register(bus_, ak::kAddress, ak::kWia, wia)) {
    if (ec == std::errc::no_such_device_or_address || ec.value() == EREMOTEIO) mag_state_ = MagnetometerState::absent;
    return ec;
  }
  mag_wia_ = wia;
  if (wia != ak::kWiaValue) {
    mag_state_ = MagnetometerState::wrong_id;
    return errno_error(ENODEV);
  }
  // Soft reset (every register to its default, power-down), confirmed by CNTL1 reading 0.
  const auto set_mode = [&](std::uint8_t mode) -> std::error_code {
    if (const std::error_code ec = write_register(bus_, ak::kAddress, ak::kCntl1, mode)) return ec;
    sleeper.sleep_for(config_.mag_mode_wait_s);
    std::uint8_t cntl1 = 0xFF;
    if (const std::error_code ec = read_register(bus_, ak::kAddress, ak::kCntl1, cntl1)) return ec;
    return cntl1 == mode ? std::error_code{} : errno_error(EIO);
  };
  if (const std::error_code ec = write_register(bus_, ak::kAddress, ak::kCntl2, ak::kCntl2Srst)) return ec;
  sleeper.sleep_for(config_.mag_mode_wait_s);
  std::uint8_t cntl1 = 0xFF;
  if (const std::error_code ec = read_register(bus_, ak::kAddress, ak::kCntl1, cntl1)) return ec;
  if (cntl1 != ak::kModePowerDown) return errno_error(EIO);

  // Fuse-ROM mode, confirmed before the ASA is read (outside it the ASA reads 0).
  if (const std::error_code ec = set_mode(ak::kModeFuseRom)) return ec;
  std::uint8_t asa[3] = {};
  if (const std::error_code ec = read_registers(bus_, ak::kAddress, ak::kAsax, asa)) return ec;
  for (int i = 0; i < 3; ++i) {
    asa_raw_[static_cast<std::size_t>(i)] = asa[i];
    asa_[static_cast<std::size_t>(i)] = ak::sensitivity_adjustment(asa[i]);
  }
  // Mode changes pass through power-down, Twat apart.
  if (const std::error_code ec = set_mode(ak::kModePowerDown)) return ec;
  for (const std::uint8_t a : asa) {
    if (a == 0x00 || a == 0xFF) {
      // 0xFF scales by 1.5, 0x00 by 0.5: an unprogrammed fuse ROM or a bus that reads 0xFF.
      mag_state_ = MagnetometerState::bad_fuse_rom;
      return errno_error(ERANGE);
    }
  }
  const std::uint8_t mode = ak::kCntl1Bit16 | ak::kModeContinuous2;
  if (const std::error_code ec = write_register(bus_, ak::kAddress, ak::kCntl1, mode)) return ec;
  if (const std::error_code ec = read_register(bus_, ak::kAddress, ak::kCntl1, cntl1)) return ec;
  if (cntl1 != mode) return errno_error(EIO);
  return {};
}

std::error_code Mpu9250::verify_configuration() {
  if (!initialised_) return errno_error(ENODEV);
  ChipKind kind = ChipKind::unknown;
  if (const std::error_code ec = probe(kind)) return ec;
  if (kind != chip_) return errno_error(ENODEV);
  std::uint8_t readback[5] = {};
  if (const std::error_code ec = read_registers(bus_, address_, reg::kSmplrtDiv, readback)) return ec;
  if (std::memcmp(readback, wanted_config_.data(), sizeof readback) != 0) return errno_error(EIO);
  std::uint8_t pwr = 0;
  if (const std::error_code ec = read_register(bus_, address_, reg::kPwrMgmt1, pwr)) return ec;
  if ((pwr & (reg::kPwrMgmt1Sleep | reg::kPwrMgmt1ClkselMask)) != reg::kPwrMgmt1ClkselPll) return errno_error(EIO);
  if (mag_active_) {
    std::uint8_t cntl1 = 0;
    if (const std::error_code ec = read_register(bus_, ak::kAddress, ak::kCntl1, cntl1)) return ec;
    if (cntl1 != (ak::kCntl1Bit16 | ak::kModeContinuous2)) return errno_error(EIO);
  }
  // The next burst is compared with a fresh one, not with what was read before the outage.
  restart_burst_comparison();
  return {};
}

void Mpu9250::restart_burst_comparison() {
  have_last_burst_ = false;
  stale_run_ = 0;
  // The repeats of a run that ended in a reset do not count against the chip's change rate: a
  // chip still frozen after its reset is frozen again, however many resets it takes.
  change_rate_ = change_rate_at_run_start_;
}

namespace {
// Gain of burst_change_rate_before_run's exponential mean: about the last 16 bursts.
constexpr double kBurstChangeRateGain = 1.0 / 16.0;
}  // namespace

std::error_code Mpu9250::read_accel_gyro(fusion::ImuSample& sample, Mpu9250Status& status) {
  status.chip = chip_;
  status.data_valid = false;
  status.stale = false;
  sample.has_accel = sample.has_gyro = sample.has_temperature = false;
  status.new_sample_known = status.new_sample = false;
  if (!initialised_) return errno_error(ENODEV);
  // With the data-ready interrupt on, INT_STATUS (0x3A) leads the burst: one byte more.
  std::uint8_t burst[1 + kAccelTempGyroBurstBytes];
  const bool with_status = config_.data_ready_interrupt;
  const std::uint8_t* raw = with_status ? burst + 1 : burst;
  if (const std::error_code ec = with_status
                                     ? read_registers(bus_, address_, reg::kIntStatus, std::span<std::uint8_t>(burst))
                                     : read_registers(bus_, address_, reg::kAccelXoutH,
                                                      std::span<std::uint8_t>(burst, kAccelTempGyroBurstBytes)))
    return ec;
  if (with_status) {
    status.new_sample_known = true;
    status.new_sample = (burst[0] & reg::kIntStatusRawDataRdy) != 0;
  }

  const double a = accel_mps2_per_lsb_;
  const double g = gyro_radps_per_lsb_;
  sample.accel_mps2 = fusion::Vec3(a * be16(raw + 0), a * be16(raw + 2), a * be16(raw + 4));
  sample.temperature_degC = static_cast<double>(be16(raw + 6)) / reg::kTempSensitivityLsbPerDegC + reg::kTempOffsetDegC;
  sample.gyro_radps = fusion::Vec3(g * be16(raw + 8), g * be16(raw + 10), g * be16(raw + 12));
  sample.has_accel = sample.has_gyro = sample.has_temperature = true;
  status.data_valid = true;

  status.stale = have_last_burst_ && std::memcmp(raw, last_burst_.data(), kAccelTempGyroBurstBytes) == 0;
  stale_run_ = status.stale ? stale_run_ + 1U : 0U;
  if (have_last_burst_) {
    if (stale_run_ <= 1U) change_rate_at_run_start_ = change_rate_;  // no run, or its first repeat
    change_rate_ += kBurstChangeRateGain * ((status.stale ? 0.0 : 1.0) - change_rate_);
  }
  std::memcpy(last_burst_.data(), raw, kAccelTempGyroBurstBytes);
  have_last_burst_ = true;
  return {};
}

std::error_code Mpu9250::read_magnetometer(fusion::ImuSample& sample, Mpu9250Status& status) {
  status.mag_fresh = status.mag_overflow = status.mag_overrun = false;
  sample.has_mag = false;
  if (!mag_active_) return {};
  std::uint8_t raw[kMagnetometerBurstBytes];  // ST1, HXL..HZH, ST2: reading ST2 ends the read
  if (const std::error_code ec = read_registers(bus_, ak::kAddress, ak::kSt1, raw)) return ec;
  const std::uint8_t st1 = raw[0];
  const std::uint8_t st2 = raw[7];
  status.mag_overrun = (st1 & ak::kSt1Dor) != 0;
  if ((st1 & ak::kSt1Drdy) == 0) return {};  // no new measurement since the last read
  if ((st2 & ak::kSt2Hofl) != 0) {
    status.mag_overflow = true;  // the values are not a measurement of the field
    return {};
  }
  const double lsb = (st2 & ak::kSt2Bitm) != 0 ? ak::kMicroteslaPerLsb16 : ak::kMicroteslaPerLsb14;
  const double mx = lsb * asa_[0] * le16(raw + 1);
  const double my = lsb * asa_[1] * le16(raw + 3);
  const double mz = lsb * asa_[2] * le16(raw + 5);
  // AK8963 axes: x along the accel y, y along the accel x, z opposite the accel z.
  sample.field_uT = fusion::Vec3(my, mx, -mz);
  sample.has_mag = true;
  status.mag_fresh = true;
  return {};
}

std::error_code Mpu9250::read(fusion::ImuSample& sample, Mpu9250Status& status, const Clock& clock) {
  const std::error_code burst = read_accel_gyro(sample, status);
  sample.t_s = clock.now_s();
  if (burst) {
    // The chip did not answer: asking its magnetometer too would only add a second failure.
    sample.has_mag = false;
    status.mag_fresh = status.mag_overflow = status.mag_overrun = false;
    return burst;
  }
  return read_magnetometer(sample, status);
}

}  // namespace imu::hal
