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
  unknown,    // not probed yet, or WHO_AM_I unreadable or not of the family
  mpu6500,    // WHO_AM_I 0x70: accel + gyro only
  mpu9250,    // WHO_AM_I 0x71
  mpu9255,    // WHO_AM_I 0x73
  mpu6515,    // WHO_AM_I 0x74: accel + gyro only
  variant75,  // WHO_AM_I 0x75: sold as MPU-9250; accel/gyro work, the AK8963 is often absent
  mpu6880,    // WHO_AM_I 0x78: accel + gyro only
};
const char* to_string(ChipKind kind);
// The kind a WHO_AM_I value means; unknown for any other value.
ChipKind chip_kind_from_who_am_i(std::uint8_t who_am_i);
// An AK8963 is looked for behind the chip: on the MPU-9250/9255, and on the 0x75 variant
// (which may or may not carry one).
inline bool has_magnetometer(ChipKind kind) {
  return kind == ChipKind::mpu9250 || kind == ChipKind::mpu9255 || kind == ChipKind::variant75;
}
// Not an MPU-9250 or MPU-9255 but run as one: the warning the service logs (value and what
// it means); nullptr for the two.
const char* variant_warning(ChipKind kind);

// Why the magnetometer is or is not read (per sensor, in status and logs).
enum class MagnetometerState : std::uint8_t {
  off,           // not requested (config)
  active,        // initialised, read every cycle
  not_in_chip,   // the chip kind has no AK8963 die
  absent,        // nothing answers at 0x0C with the bypass on
  wrong_id,      // something answers with a WIA other than 0x48
  bad_fuse_rom,  // ASA 0x00 or 0xFF (a scale of 0.5x or 1.5x): not a programmed fuse ROM
  failed,        // a mode change not confirmed, or a bus error during its initialisation
};
const char* to_string(MagnetometerState state);

// How the INT pin drives its line (INT_PIN_CFG.OPEN and ACTL). A line shared by several
// chips needs open-drain, active-low and a pull-up; a dedicated line may be push-pull.
enum class IntPinDrive : std::uint8_t { push_pull, open_drain };
enum class IntPinPolarity : std::uint8_t { active_high, active_low };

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
  // Data-ready interrupt (INT_ENABLE.RAW_RDY_EN): INT pulses (50 us) at every sample, and each
  // read also takes INT_STATUS (a 15-byte burst from 0x3A) to tell a new sample from one
  // already read. The pin's electrical setting is written either way.
  bool data_ready_interrupt = false;
  IntPinDrive int_drive = IntPinDrive::push_pull;
  IntPinPolarity int_polarity = IntPinPolarity::active_high;
  // Waits during initialisation: after H_RESET the chip is polled every reset_poll_s until it
  // answers with the reset done, at most reset_timeout_s (start-up: 100 ms max); then
  // wake_settle_s between the wake and the configuration writes (the Linux driver waits
  // 5-10 ms); then gyro_startup_s before the first sample is used (gyro start-up 35 ms typ.);
  // mag_mode_wait_s after each AK8963 reset or mode change (Twat 100 us).
  double reset_timeout_s = 0.15;
  double reset_poll_s = 0.005;
  double wake_settle_s = 0.01;
  double gyro_startup_s = 0.07;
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
  // With data_ready_interrupt: INT_STATUS was read with the burst, and whether it said the
  // sample is new (RAW_DATA_RDY_INT). Known and not new: the sample was read before.
  bool new_sample_known = false;
  bool new_sample = false;
  ChipKind chip = ChipKind::unknown;
};

class Mpu9250 {
 public:
  explicit Mpu9250(I2cBus& bus, std::uint16_t address = 0x68);

  // Reads WHO_AM_I only. ENODEV (with `kind` unknown) for a value not of the family.
  std::error_code probe(ChipKind& kind, std::uint8_t* who_am_i = nullptr);

  // Full initialisation (not real-time): WHO_AM_I, reset (polled until done; ETIMEDOUT after
  // reset_timeout_s), wake on the PLL, settle, ranges, DLPF, divider, INT pin, read-back
  // check (EIO on mismatch), gyro start-up, then — on chips with one and when enabled — the
  // AK8963: bypass on, I2C master off, WIA, soft reset, fuse ROM (mode confirmed, ASA
  // checked), continuous mode 2, 16-bit. A failing magnetometer does not fail the sensor: it
  // then runs accel/gyro only and magnetometer_state() / magnetometer_error() say why.
  // Returns the error that makes the sensor unusable.
  std::error_code initialise(const Mpu9250Config& config, Sleeper& sleeper);

  // The same initialisation without blocking, for the sampling loop: begin_initialise()
  // checks WHO_AM_I and resets the chip; continue_initialise(now) does nothing before
  // initialise_due_s() (EINPROGRESS meanwhile), then polls the reset, wakes, configures and
  // checks the chip and waits out the gyro start-up, one step a call. {} once initialised();
  // any other error ends the attempt. Only the magnetometer's 1 ms waits go through `sleeper`.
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
  MagnetometerState magnetometer_state() const { return mag_state_; }
  std::uint8_t magnetometer_wia() const { return mag_wia_; }  // as read (0 when nothing answered)
  std::uint8_t who_am_i() const { return who_am_i_; }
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
  // The share of recent bursts (an exponential mean over about 16) that differed from the one
  // before, as it was when the current run of repeats began: about 1 for a chip whose noise
  // spans more than one LSB, low for a quieter one. Kept across re-initialisations; 0 at first.
  double burst_change_rate_before_run() const { return change_rate_at_run_start_; }

  // Decoding, exposed for tests and replay tools: big-endian int16 at `bytes`.
  static std::int16_t be16(const std::uint8_t* bytes);
  static std::int16_t le16(const std::uint8_t* bytes);

 private:
  std::error_code init_magnetometer(Sleeper& sleeper);
  std::error_code write_configuration(double now_s);
  void restart_burst_comparison();
  enum class InitPhase : std::uint8_t { idle, resetting, settling, starting_gyro };

  I2cBus& bus_;
  std::uint16_t address_;
  Mpu9250Config config_{};
  ChipKind chip_ = ChipKind::unknown;
  bool initialised_ = false;
  bool mag_active_ = false;
  std::error_code mag_error_;
  MagnetometerState mag_state_ = MagnetometerState::off;
  std::uint8_t mag_wia_ = 0;
  std::uint8_t who_am_i_ = 0;
  std::uint8_t int_pin_cfg_ = 0;  // INT_PIN_CFG without BYPASS_EN
  std::array<double, 3> asa_{1.0, 1.0, 1.0};
  std::array<std::uint8_t, 3> asa_raw_{128, 128, 128};
  double gyro_radps_per_lsb_ = 0.0;
  double accel_mps2_per_lsb_ = 0.0;
  InitPhase init_phase_ = InitPhase::idle;
  double init_due_s_ = 0.0;
  double reset_deadline_s_ = 0.0;
  std::array<std::uint8_t, 5> wanted_config_{};  // SMPLRT_DIV..ACCEL_CONFIG2 as written
  std::array<std::uint8_t, 14> last_burst_{};
  bool have_last_burst_ = false;
  std::uint32_t stale_run_ = 0;
  double change_rate_ = 0.0;
  double change_rate_at_run_start_ = 0.0;
};

}  // namespace imu::hal
