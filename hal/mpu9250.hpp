// MPU-9250 / MPU-9255 (and MPU-6500, which lacks the magnetometer) driver over an I2cBus.
// The AK8963 magnetometer is reached through the MPU's I2C bypass at 0x0C on the same bus
// segment. Initialisation may block (through the caller's Sleeper); the read functions are
// real-time safe: no allocation, no exceptions, no waiting.
#pragma once

#include <array>
#include <cstdint>
#include <system_error>

#include "fusion/types.hpp"
#include "hal/clock.hpp"
#include "hal/i2c_bus.hpp"
#include "hal/sleeper.hpp"

namespace imu::hal {

enum class ChipKind : std::uint8_t {
  unknown,  // not probed yet, or WHO_AM_I unreadable
  mpu6500,  // WHO_AM_I 0x70: accel + gyro only
  mpu9250,  // WHO_AM_I 0x71
  mpu9255,  // WHO_AM_I 0x73
};
const char* to_string(ChipKind kind);
// The kind a WHO_AM_I value means; unknown for any other value.
ChipKind chip_kind_from_who_am_i(std::uint8_t who_am_i);
inline bool has_magnetometer(ChipKind kind) { return kind == ChipKind::mpu9250 || kind == ChipKind::mpu9255; }

// Gyro DLPF bandwidth (CONFIG.DLPF_CFG); the accelerometer gets the nearest of its own
// bandwidths (ACCEL_CONFIG2.A_DLPF_CFG with the same index).
enum class DlpfBandwidth : std::uint8_t {
  hz250 = 0,  // gyro 250 Hz / accel 218 Hz; internal rate 8 kHz, the divider does not apply
  hz184 = 1,  // gyro 184 Hz / accel 218 Hz
  hz92 = 2,   // 92 / 99 Hz
  hz41 = 3,   // 41 / 44.8 Hz
  hz20 = 4,   // 20 / 21.2 Hz
  hz10 = 5,   // 10 / 10.2 Hz
  hz5 = 6,    // 5 / 5.05 Hz
};

struct Mpu9250Config {
  int gyro_range_dps = 2000;  // 250, 500, 1000, 2000 (2000: fast motion does not clip)
  int accel_range_g = 8;      // 2, 4, 8, 16
  DlpfBandwidth dlpf = DlpfBandwidth::hz41;
  // Output data rate = 1 kHz / (1 + divider) with the DLPF on. 0 (1 kHz) means every host
  // read at up to a few hundred Hz finds a fresh sample.
  std::uint8_t sample_rate_divider = 0;
  bool magnetometer = true;  // AK8963 in continuous mode 2 (100 Hz, 16-bit)
  // Waits during initialise() (datasheet: start-up up to 100 ms, gyro start-up 35 ms,
  // AK8963 mode changes 100 us).
  double reset_wait_s = 0.1;
  double wake_wait_s = 0.05;
  double mag_mode_wait_s = 0.001;
};

// EINVAL for a range or bandwidth the chip does not have.
std::error_code validate(const Mpu9250Config& config);
// The rate at which the chip refreshes its data registers under `config`.
double output_data_rate_hz(const Mpu9250Config& config);
double gyro_bandwidth_hz(const Mpu9250Config& config);
double accel_bandwidth_hz(const Mpu9250Config& config);
// Age of a gyro reading at its latch instant (the DLPF's group delay, datasheet figure).
double gyro_group_delay_s(const Mpu9250Config& config);
// Age of an accelerometer reading at its latch instant (the A_DLPF's group delay, register
// map ACCEL_CONFIG 2 table, ACCEL_FCHOICE_B = 0; A_DLPF_CFG follows config.dlpf).
double accel_group_delay_s(const Mpu9250Config& config);

// What one read produced, besides the values.
struct Mpu9250Status {
  bool data_valid = false;    // accel, gyro and temperature decoded from a good burst read
  bool stale = false;         // the 14 bytes equal the previous read's: no new sample since
                              // (reading faster than the ODR) or the chip's registers froze;
                              // the values are still a measurement, consumers decide
  bool mag_fresh = false;     // a new magnetometer measurement was read and used (has_mag)
  bool mag_overflow = false;  // ST2.HOFL: the measurement was discarded
  bool mag_overrun = false;   // ST1.DOR: a measurement was missed since the last read
  ChipKind chip = ChipKind::unknown;
};

class Mpu9250 {
 public:
  explicit Mpu9250(I2cBus& bus, std::uint16_t address = 0x68);

  // Reads WHO_AM_I only. ENODEV (with `kind` unknown) for an unexpected value.
  std::error_code probe(ChipKind& kind, std::uint8_t* who_am_i = nullptr);

  // Full initialisation (not real-time): WHO_AM_I, reset, wake on the PLL, ranges, DLPF,
  // divider, read-back check (EIO on mismatch), then — on chips with one and when enabled —
  // the AK8963: bypass on, I2C master off, WIA, fuse ROM (ASA), continuous mode 2, 16-bit.
  // A failing magnetometer does not fail the sensor: it then runs accel/gyro only and
  // magnetometer_error() says why. Returns the error that makes the sensor unusable.
  std::error_code initialise(const Mpu9250Config& config, Sleeper& sleeper);

  // The same initialisation without blocking, for the sampling loop: begin_initialise()
  // checks WHO_AM_I and resets the chip; continue_initialise(now) does nothing until the
  // reset and the gyro start-up waits have passed (EINPROGRESS meanwhile), then configures
  // and checks it. {} once initialised(); any other error ends the attempt. Only the
  // magnetometer's three 1 ms mode-change waits still go through `sleeper`.
  std::error_code begin_initialise(const Mpu9250Config& config, double now_s);
  std::error_code continue_initialise(double now_s, Sleeper& sleeper);
  bool initialising() const { return init_phase_ != InitPhase::idle; }
  double initialise_due_s() const { return init_due_s_; }  // when continue_initialise acts next

  // After the chip stopped answering for a while (loose connector, bus glitch, a hung mux):
  // checks, without resetting or waiting, that it is still the chip initialise() set up —
  // WHO_AM_I, the five configuration registers, the power/clock setting, and (when it was
  // active) the magnetometer's mode. {} means reading may resume at once; EIO means the
  // registers changed (e.g. it lost power) and initialise() is needed; ENODEV when it was
  // never initialised. A few short transfers: real-time safe.
  std::error_code verify_configuration();

  bool initialised() const { return initialised_; }
  ChipKind chip_kind() const { return chip_; }
  bool magnetometer_active() const { return mag_active_; }
  std::error_code magnetometer_error() const { return mag_error_; }
  // Hadj/H per AK8963 axis (its own axes), from the fuse ROM.
  const std::array<double, 3>& mag_sensitivity_adjustment() const { return asa_; }
  const std::array<std::uint8_t, 3>& mag_fuse_rom() const { return asa_raw_; }
  const Mpu9250Config& config() const { return config_; }
  std::uint16_t address() const { return address_; }

  // One 14-byte burst from ACCEL_XOUT_H: sets accel, temperature, gyro (and their has_*)
  // in sensor axes and SI units. Does not touch t_s or the field. On error the has_* flags
  // are cleared and status.data_valid is false.
  std::error_code read_accel_gyro(fusion::ImuSample& sample, Mpu9250Status& status);
  // ST1..ST2 (8 bytes from 0x02) from the AK8963: sets field_uT (mapped into the accel/gyro
  // axes, sensitivity-adjusted) and has_mag when a new, non-overflowed measurement was there.
  // No transfer (and {}) when the magnetometer is not active.
  std::error_code read_magnetometer(fusion::ImuSample& sample, Mpu9250Status& status);
  // Both, stamping t_s with clock.now_s() right after the burst. Returns the first error.
  std::error_code read(fusion::ImuSample& sample, Mpu9250Status& status, const Clock& clock);

  std::uint32_t consecutive_stale_reads() const { return stale_run_; }

  // Decoding, exposed for tests and replay tools: big-endian int16 at `bytes`.
  static std::int16_t be16(const std::uint8_t* bytes);
  static std::int16_t le16(const std::uint8_t* bytes);

 private:
  std::error_code init_magnetometer(Sleeper& sleeper);
  enum class InitPhase : std::uint8_t { idle, resetting, waking };

  I2cBus& bus_;
  std::uint16_t address_;
  Mpu9250Config config_{};
  ChipKind chip_ = ChipKind::unknown;
  bool initialised_ = false;
  bool mag_active_ = false;
  std::error_code mag_error_;
  std::array<double, 3> asa_{1.0, 1.0, 1.0};
  std::array<std::uint8_t, 3> asa_raw_{128, 128, 128};
  double gyro_radps_per_lsb_ = 0.0;
  double accel_mps2_per_lsb_ = 0.0;
  InitPhase init_phase_ = InitPhase::idle;
  double init_due_s_ = 0.0;
  std::array<std::uint8_t, 5> wanted_config_{};  // SMPLRT_DIV..ACCEL_CONFIG2 as written
  std::array<std::uint8_t, 14> last_burst_{};
  bool have_last_burst_ = false;
  std::uint32_t stale_run_ = 0;
};

}  // namespace imu::hal
