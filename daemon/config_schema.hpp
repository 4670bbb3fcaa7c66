// The config schema (internal to the config files of daemon/). One description of every
// section (the describe_* templates below) drives five visitors, so parsing, range checking,
// the commented default file, the key reference and the reload comparison can never disagree
// about a key:
//   Reader    YAML -> structs: structure, types, unknown keys; records where each key was
//             (config_reader.cpp)
//   Checker   ranges and allowed values of every field, loaded or built in code (config_rules.cpp)
//   Emitter   structs -> YAML, optionally commented (config_writers.cpp)
//   DocWriter the Markdown key reference (config_writers.cpp)
//   Flattener structs -> "key.path" -> canonical text, for comparison and reload (config_compare.cpp)
// Each describe_* names the keys of one struct, with documentation and limits; the visitor
// decides what happens. The sim section's keys are in sim_config_schema.hpp. Cross-key rules
// (unique names/channels, fault sensor indices, ...) are in config_rules.cpp.
#pragma once

#include <cstddef>
#include <limits>

#include "daemon/config.hpp"
#include "daemon/config_values.hpp"
#include "daemon/sim_config_schema.hpp"

namespace imu::daemon::config_detail {

template <class V>
void describe_gpio(V& v, GpioLineConfig& g) {
  v.text({"chip", "", "GPIO chip: a name in /dev (gpiochip0) or a full path."}, g.chip, TextRule::nonempty);
  v.integer({"line", "", "Line offset on the chip; -1 = not connected."}, g.line, IntLimits{-1, 1023},
            IntStyle::decimal);
}

// The keys of board.timing and board.sensors[].timing; `scope` says what an unset key means.
template <class V>
void describe_timing(V& v, TimingConfig& t, const char* scope) {
  const std::string unset = scope;
  const std::string held =
      " plus half the period the registers hold a sample for (0.5 ms at the 1 kHz output rate the "
      "sampler sets; none for the data-ready reference, read as its sample appears)";
  const std::string gyro = "Age of a gyroscope sample at its timestamp: for an MPU-9250 its DLPF's group delay" + held +
                           ". " + unset +
                           " the datasheet's delay for board.sensors[].dlpf_hz (5.9 ms at 41 Hz, so 6.4 ms; "
                           "no delay on a simulated board with sim.chip_timing instantaneous, so 0.5 ms), and "
                           "the hold's spread (a period over sqrt(12)) makes the rate's change rate noise; a "
                           "written delay carries no spread.";
  const std::string accel = "Age of an accelerometer sample at its timestamp: its A_DLPF group delay" + held + ". " +
                            unset +
                            " the datasheet's delay for board.sensors[].dlpf_hz (4.88 ms at 41 Hz, the "
                            "accelerometer's 44.8 Hz row, so 5.38 ms; no delay on a simulated board with "
                            "sim.chip_timing instantaneous, so 0.5 ms).";
  const std::string mag = "Age of a magnetometer sample when it is read. " + unset +
                          " 10 ms for a real "
                          "AK8963 (half its 100 Hz period, its conversion and the read), 5 ms (half the "
                          "period) on the simulated board.";
  v.optional_real({"gyro_delay_s", "s", gyro.c_str()}, t.gyro_delay_s, closed(0.0, 0.5));
  v.optional_real({"accel_delay_s", "s", accel.c_str()}, t.accel_delay_s, closed(0.0, 0.5));
  v.optional_real({"mag_age_s", "s", mag.c_str()}, t.mag_age_s, closed(0.0, 0.5));
}

template <class V>
void describe_sensor(V& v, SensorConfig& s) {
  v.text({"name", "", "Name of the sensor in status, logs and health topics; unique on the board.", true}, s.name,
         TextRule::name);
  v.triple({"position_m", "m",
            "Position of the sensor in the board frame (the lever arm used to combine the "
            "accelerometers)."},
           s.position_m, closed(-10.0, 10.0), "[x, y, z]");
  v.triple({"rotation_deg", "deg",
            "Orientation of the sensor's axes in the board frame, [yaw, pitch, roll]: "
            "R_board_from_sensor = Rz(yaw)·Ry(pitch)·Rx(roll)."},
           s.rotation_deg, closed(-360.0, 360.0), "[yaw, pitch, roll]");
  v.integer({"mux_channel", "",
             "Multiplexer channel the sensor is on; unique when the multiplexer is enabled. "
             "The default depends on the entry's position: 2, 4, 5, 7 (the thesis board), then "
             "0, 1, 3, 6."},
            s.mux_channel, IntLimits{0, 7}, IntStyle::decimal);
  v.int_choice({"address", "", "7-bit I2C address of the MPU-9250: 0x68 with AD0 low, 0x69 with AD0 high."}, s.address,
               kSensorAddresses, IntStyle::hex);
  v.boolean({"magnetometer", "",
             "Read the AK8963 magnetometer in the MPU-9250; false for a chip without one "
             "(MPU-6500) or with a broken one."},
            s.magnetometer);
  v.int_choice({"gyro_range_dps", "deg/s",
                "Gyroscope full scale (GYRO_FS_SEL). At 2000 fast motion does not clip "
                "and the resolution (0.061 deg/s per LSB) is still below the noise."},
               s.gyro_range_dps, kGyroRanges, IntStyle::decimal);
  v.int_choice({"accel_range_g", "g",
                "Accelerometer full scale (ACCEL_FS_SEL). 8 g leaves headroom for taps and "
                "vibration, which clip at 2 or 4 g and then bias the attitude; its resolution "
                "(0.24 mg per LSB) is ten times below the noise."},
               s.accel_range_g, kAccelRanges, IntStyle::decimal);
  v.int_choice({"dlpf_hz", "Hz",
                "Digital low-pass bandwidth of gyroscope and accelerometer (DLPF_CFG and "
                "A_DLPF_CFG). Keep it below half of fusion.rate_hz against aliasing: 41 for 100 "
                "Hz, 92 for 200 Hz, 184 for 500 Hz. The estimator allows for the filter's "
                "group delay (datasheet: 5.9 ms at 41 Hz); so do the simulated chips, unless "
                "sim.chip_timing is instantaneous."},
               s.dlpf_hz, kDlpfBandwidths, IntStyle::decimal);
  v.section({"noise", "",
             "This sensor's noise figures, replacing the fusion.* datasheet values (e.g. measured "
             "with imuctl allan); null = use fusion.*."},
            [&] {
              v.optional_real({"gyro_noise_density_dps_rthz", "deg/s/sqrt(Hz)", "Gyroscope white-noise density."},
                              s.noise.gyro_noise_density_dps_rthz, positive(1.0));
              v.optional_real({"accel_noise_density_ug_rthz", "ug/sqrt(Hz)", "Accelerometer white-noise density."},
                              s.noise.accel_noise_density_ug_rthz, positive(10000.0));
              v.optional_real({"mag_noise_uT", "uT", "Magnetometer noise per sample (1 sigma)."}, s.noise.mag_noise_uT,
                              positive(100.0));
            });
  v.section({"timing", "",
             "This sensor's sample ages, replacing board.timing (e.g. for a recording from "
             "another IMU); null = use board.timing."},
            [&] { describe_timing(v, s.timing, "null = board.timing's, and where that is null too"); });
}

template <class V>
void describe_board(V& v, BoardConfig& b) {
  v.choice({"kind", "",
            "Which board to read. simulated: the register-level simulated board driven by the sim "
            "section (no hardware); linux_i2c: the real board on i2c_device."},
           b.kind, kBoardKinds);
  v.text({"i2c_device", "", "Linux I2C adapter (i2c-dev) the board is connected to."}, b.i2c_device,
         TextRule::nonempty);
  v.int_choice({"bus_speed_hz", "Hz",
                "I2C clock of the adapter. Linux sets it in the device tree (e.g. "
                "dtparam=i2c_arm_baudrate=400000 on a Raspberry Pi); the service budgets the "
                "sampling cycle with it and the simulated bus times transfers with it."},
               b.bus_speed_hz, kBusSpeeds, IntStyle::decimal);
  v.real({"bus_speed_ratio", "",
          "The SCL the adapter actually produces as a share of bus_speed_hz, for the bus "
          "budget. A Raspberry Pi divides its VPU core clock, which scales: 400 kHz was "
          "measured as 250 kHz (0.625) on a Pi 3, and a Pi 4 halved it (0.5). 1 for a "
          "measured nominal clock (e.g. a fixed core_freq)."},
         b.bus_speed_ratio, positive(1.0));
  v.real({"bus_transfer_overhead_us", "us",
          "Fixed cost of one bus transfer beyond its wire time (the ioctl, the adapter's "
          "set-up and completion interrupt, the wake-up), for the bus budget; a cycle makes "
          "one transfer per mux select, accel/gyro burst and magnetometer read. Compare "
          "imuctl status's bus time with its model to measure it."},
         b.bus_transfer_overhead_us, closed(0.0, 10000.0));
  v.integer({"i2c_timeout_ms", "ms",
             "How long one transfer may take before the adapter gives up (I2C_TIMEOUT, whole 10 ms "
             "units, rounded up); a slave holding SDA costs this much per transfer. 0 = derived from "
             "fusion.rate_hz: half the period, at least 10 ms (the kernel's default is 1000)."},
            b.i2c_timeout_ms, IntLimits{0, 1000}, IntStyle::decimal);
  v.section({"mux", "", "TCA9548A I2C multiplexer in front of the sensors."}, [&] {
    v.boolean({"enabled", "",
               "The sensors sit behind the multiplexer. false: all on the adapter directly, told "
               "apart by address alone (so at most two, 0x68 and 0x69)."},
              b.mux.enabled);
    v.integer({"address", "", "7-bit I2C address of the multiplexer (0x70 plus the A2..A0 straps)."}, b.mux.address,
              IntLimits{0x70, 0x77}, IntStyle::hex);
    v.section({"reset_gpio", "", "GPIO wired to the multiplexer's active-low RESET, pulsed to recover a stuck bus."},
              [&] { describe_gpio(v, b.mux.reset_gpio); });
  });
  v.section({"data_ready_gpio", "",
             "GPIO wired to the INT (data ready) pin of one sensor, the reference whose samples "
             "pace the loop (sampler.data_ready_mode); the other sensors are read each cycle "
             "and their sample times taken from their own grids."},
            [&] {
              describe_gpio(v, b.data_ready_gpio);
              v.integer({"sensor", "", "The sensor (board.sensors index) whose INT pin is on the line."},
                        b.data_ready_gpio.sensor, IntLimits{0, fusion::kMaxSensors - 1}, IntStyle::decimal);
              v.choice({"drive", "",
                        "How the INT pins drive the line: push_pull (a line of its own) or "
                        "open_drain (needs a pull-up; a shared line needs it)."},
                       b.data_ready_gpio.drive, kIntDrives);
              v.choice({"polarity", "",
                        "The INT pins' active level: active_high (rising edges) or active_low "
                        "(falling edges; a shared open-drain line needs it)."},
                       b.data_ready_gpio.polarity, kIntPolarities);
              v.boolean({"shared", "",
                         "Every sensor's INT pin is on this line (tied together): only the "
                         "reference's interrupt is enabled; needs drive open_drain and polarity "
                         "active_low."},
                        b.data_ready_gpio.shared);
            });
  v.section({"timing", "",
             "How old each sample is at its timestamp, for every sensor (a sensor's own timing "
             "overrides it). The estimator allows for these ages; set them for a recording from "
             "another IMU, or one whose timestamps are taken elsewhere. To find a recording's "
             "delay: cross-correlate the gyroscope against the truth's angular rate (the lag of "
             "the peak), or the accelerometer's tilt against the gyro-integrated tilt."},
            [&] { describe_timing(v, b.timing, "null ="); });
  v.list(
      {"sensors", "", "The sensors, in order: sensor k is the k-th entry (0-based).", true}, b.sensors, std::size_t{1},
      static_cast<std::size_t>(fusion::kMaxSensors), [](std::size_t i) { return default_sensor(static_cast<int>(i)); },
      [&](SensorConfig& s, std::size_t) { describe_sensor(v, s); });
}

template <class V>
void describe_magnetic_rejection(V& v, MagneticRejectionConfig& m) {
  v.boolean({"enabled", "",
             "Reject disturbed magnetometer samples (norm, dip and innovation gate). "
             "false: every field sample corrects the heading."},
            m.enabled);
  v.real({"norm_tolerance_percent", "%",
          "A field whose magnitude (low-passed) differs more than this "
          "percentage from the learned field magnitude is disturbed."},
         m.norm_tolerance_percent, positive(100.0));
  v.real({"dip_tolerance_deg", "deg",
          "A sample whose dip angle differs more than this from the learned "
          "dip is disturbed."},
         m.dip_tolerance_deg, positive(90.0));
  v.real({"min_undisturbed_time_s", "s",
          "The field must look undisturbed this long before it is fused "
          "again."},
         m.min_undisturbed_time_s, closed(0.0, 60.0));
  v.real({"max_rejection_time_s", "s",
          "A disturbed field that stays the same this long is accepted as "
          "the new reference (the environment changed)."},
         m.max_rejection_time_s, positive(3600.0));
  v.real({"offset_window_s", "s",
          "A refused field is fitted, over the attitudes the gyroscope holds, for "
          "an offset fixed to the board (a magnet, a steel part or a current "
          "attached to it: a new hard iron); an offset that explains the "
          "refused field and gives back the Earth field is taken out of every "
          "reading. This is the fit's memory: how long the gyro-held heading "
          "is trusted. 0: no offset is tracked."},
         m.offset_window_s, closed(0.0, 600.0));
}

template <class V>
void describe_accel_rejection(V& v, AccelRejectionConfig& a) {
  v.boolean({"enabled", "",
             "Reject accelerometer samples that are not mostly gravity (norm and "
             "innovation gate). false: every sample corrects the tilt."},
            a.enabled);
  v.real({"norm_tolerance_mps2", "m/s^2",
          "A specific force (low-passed, in the world frame) whose "
          "magnitude differs more than this from gravity is rejected."},
         a.norm_tolerance_mps2, positive(50.0));
  v.real({"max_rejection_time_s", "s",
          "Refused this long without a break, the accelerometer is trusted "
          "again: the tilt is relearned from it and the gyroscope bias "
          "uncertainty reset (the filter was sure of a wrong tilt). Counted "
          "in the reset counter."},
         a.max_rejection_time_s, positive(3600.0));
}

template <class V>
void describe_rest_detection(V& v, RestDetectionConfig& r) {
  v.boolean({"enabled", "", "Detect rest and update the gyroscope biases from it."}, r.enabled);
  v.real({"gyro_threshold_dps", "deg/s", "Largest bias-corrected rotation rate that counts as rest."},
         r.gyro_threshold_dps, positive(90.0));
  v.real({"accel_threshold_mps2", "m/s^2",
          "Largest deviation of the accelerometer from its recent mean "
          "that counts as rest."},
         r.accel_threshold_mps2, positive(50.0));
  v.real({"min_duration_s", "s", "How long both must hold before the board is at rest."}, r.min_duration_s,
         positive(60.0));
}

template <class V>
void describe_fault_detection(V& v, FaultDetectionConfig& d) {
  v.boolean({"enabled", "",
             "Vote the sensors against each other and exclude outliers (needs 3 or more "
             "sensors to tell which one is wrong)."},
            d.enabled);
  v.real({"gyro_tolerance_dps", "deg/s",
          "A gyroscope further than this from the consensus is "
          "excluded."},
         d.gyro_tolerance_dps, positive(1000.0));
  v.real({"accel_tolerance_mps2", "m/s^2",
          "An accelerometer further than this from the consensus "
          "(after lever-arm correction) is excluded."},
         d.accel_tolerance_mps2, positive(100.0));
  v.real({"mag_tolerance_uT", "uT", "A magnetometer further than this from the consensus is excluded."},
         d.mag_tolerance_uT, positive(1000.0));
  v.integer({"stuck_sample_count", "",
             "The fusion's vote: this many consecutive bit-identical "
             "gyroscope (or accelerometer) samples = that channel is stuck and "
             "left out. (Separately the sampler fails a chip whose 14 data "
             "bytes read the same frozen_read_limit times running.)"},
            d.stuck_sample_count, IntLimits{2, 10000}, IntStyle::decimal);
  v.integer({"error_limit", "", "Consecutive failed bus transfers before a sensor is declared failed."}, d.error_limit,
            IntLimits{1, 1000}, IntStyle::decimal);
  v.integer({"frozen_read_limit", "",
             "This many consecutive reads returning the very same 14 data bytes "
             "= the chip's registers are frozen: it is failed and re-initialised "
             "(reset), not resumed. Noise makes two equal bursts practically "
             "impossible at the chip's 1 kHz output; 4 = within 50 ms at 100 "
             "Hz. Only for a chip whose bytes changed in most reads before: one "
             "quieter than one LSB (at rest) repeats for real."},
            d.frozen_read_limit, IntLimits{2, 1000}, IntStyle::decimal);
  v.real({"retry_period_s", "s",
          "A failed sensor is re-initialised after this long, then after twice as "
          "long each time it fails again, up to retry_max_s; also the first "
          "back-off of the multiplexer's RESET."},
         d.retry_period_s, positive(3600.0));
  v.real({"retry_max_s", "s",
          "The longest wait between re-initialisations of a failed sensor (and "
          "between RESETs of a hung multiplexer); at least retry_period_s."},
         d.retry_max_s, positive(86400.0));
  v.real({"retry_stable_s", "s",
          "A sensor that fails again sooner than this after coming back (a "
          "flapping connector) keeps doubling its wait; one that stayed up this "
          "long starts again from retry_period_s."},
         d.retry_stable_s, closed(0.0, 86400.0));
  v.real({"recovery_time_s", "s",
          "How long an excluded sensor must agree with the others before it is "
          "fused again."},
         d.recovery_time_s, closed(0.0, 3600.0));
}

// The fusion keys of the motion model (fusion.motion_model and what it reads), in the fusion
// section itself.
template <class V>
void describe_motion_model(V& v, FusionConfig& f) {
  v.choice({"motion_model", "",
            "What the filter may assume about the board's linear motion. free: nothing (it may "
            "drive away); linear acceleration is told from gravity by a low-pass. bounded: its "
            "horizontal velocity and position stay near zero (hand-held, on a gimbal or a swaying "
            "mast): sway is told from tilt by the velocity and displacement it would build up. "
            "auto: the output follows bounded until the motion goes beyond travel_sigma, then "
            "free for travel_hold_s (one filter's cost a sample while bounded is followed, two "
            "while free is: travel_replay_s). On the simulated "
            "board bounded and auto more than halve the error in moderate motion; in slow travel "
            "bounded is worse than free and auto as good. See fusion/motion_switching_ekf.hpp."},
           f.motion_model, kMotionModels);
  v.real({"bounded_velocity_sigma_mps", "m/s",
          "With motion_model bounded or auto: how far the horizontal velocity "
          "strays from zero (1 sigma). Under bounded, a velocity beyond 8 sigma "
          "is taken for travel, not sway, and forgotten."},
         f.bounded_velocity_sigma_mps, positive(100.0));
  v.real({"bounded_position_sigma_m", "m",
          "With motion_model bounded or auto: how far the board strays "
          "horizontally from where it was (1 sigma). Under bounded, a displacement "
          "beyond 8 sigma is taken for travel and forgotten."},
         f.bounded_position_sigma_m, positive(1000.0));
  v.real({"travel_sigma", "sigma",
          "With motion_model auto: a velocity or displacement beyond this many "
          "bounded_*_sigma is travel, and the output follows the free model. 3 is the "
          "lowest that no simulated sway reached (2.5 did)."},
         f.travel_sigma, closed(1.0, 100.0));
  v.real({"travel_hold_s", "s",
          "With motion_model auto: after travel, the output follows the free model until "
          "this long has passed without more."},
         f.travel_hold_s, closed(0.0, 86400.0));
  v.real({"travel_replay_s", "s",
          "With motion_model auto: while the output follows bounded, the free model does "
          "not run; at travel it starts from bounded's state of between this and twice this "
          "long before and catches up on the samples since (kept in memory: 2 x this x "
          "rate_hz). 0: both models run on every sample, twice the cost."},
         f.travel_replay_s, closed(0.0, 60.0));
}

template <class V>
void describe_fusion(V& v, FusionConfig& f) {
  v.real({"rate_hz", "Hz",
          "Output rate of the filter, and the rate the sensors are sampled at. Fractional rates "
          "are fine (a replayed recording's rate)."},
         f.rate_hz, closed(50.0, 1000.0));
  v.choice({"world_frame", "",
            "World frame of the published attitude: enu (x east, y north, z up) or ned (x "
            "north, y east, z down)."},
           f.world_frame, kWorldFrames);
  v.boolean({"use_magnetometer", "",
             "Fuse the magnetometers. false: 6-axis attitude whose heading drifts freely, "
             "for places with no usable magnetic field."},
            f.use_magnetometer);
  describe_motion_model(v, f);
  v.real({"gyro_noise_density_dps_rthz", "deg/s/sqrt(Hz)",
          "Gyroscope white-noise density of one sensor (MPU-9250 "
          "datasheet: 0.01)."},
         f.gyro_noise_density_dps_rthz, positive(1.0));
  v.real({"accel_noise_density_ug_rthz", "ug/sqrt(Hz)",
          "Accelerometer white-noise density of one sensor (MPU-9250 "
          "datasheet: 300)."},
         f.accel_noise_density_ug_rthz, positive(10000.0));
  v.real({"mag_noise_uT", "uT", "Magnetometer noise of one sensor per sample, 1 sigma (AK8963: about 0.6)."},
         f.mag_noise_uT, positive(100.0));
  v.real({"mag_age_sigma_s", "s",
          "Uncertainty (1 sigma) of the magnetometer's age (board.timing.mag_age_s) against the "
          "gyroscope's time: the filter learns the age's error from the field's heading and dip while "
          "the field turns, and its uncertainty is in the published covariance (a free-running "
          "AK8963: half its 10 ms period). 0: the age is taken as exact."},
         f.mag_age_sigma_s, closed(0.0, 0.05));
  v.real({"accel_delay_sigma_s", "s",
          "Uncertainty (1 sigma) of the accelerometer's delay (board.timing.accel_delay_s) against the "
          "gyroscope's time: in the bounded motion model the filter learns the delay's error from "
          "the velocity that a specific force turned with the attitude of another instant gives. "
          "0.003: a delay known to its DLPF row, or measured to a few ms. 0: the delay is taken as "
          "exact."},
         f.accel_delay_sigma_s, closed(0.0, 0.05));
  v.boolean({"mag_skip_repeated", "",
             "Take a field identical on all three axes to the previous one for the last measurement "
             "sent again, and skip it: for recordings of IMUs that repeat their field between "
             "measurements. false: every field is a measurement, as the drivers mark them (the "
             "AK8963's data-ready); a magnetometer quieter than one LSB repeats for real."},
            f.mag_skip_repeated);
  v.boolean({"mag_dip_corrects_tilt", "",
             "Use the field's dip as a tilt reference: the filter estimates the home field's dip and "
             "corrects the tilt across the field by the dip it measures, while the field is the home "
             "field and undisturbed. Its worth is the calibration's (mag_heading_residual_deg). false: "
             "the field corrects the heading and the gyro bias only, never the tilt."},
            f.mag_dip_corrects_tilt);
  v.real({"accel_bias_residual_mps2", "m/s^2",
          "What the accelerometer calibration leaves of the combined accelerometer's bias (1 sigma per "
          "axis): a tilt error of this over g that no measurement reveals. It is added to the published "
          "covariance (rt/imu/data orientation_covariance) and changes no estimate. Default: a six-face "
          "calibration and a few degrees C of drift; an uncalibrated MPU-9250 is nearer 0.3."},
         f.accel_bias_residual_mps2, closed(0.0, 10.0));
  v.real({"mag_heading_residual_deg", "deg",
          "What the magnetometer calibration and the surroundings leave of the field's direction error (1 "
          "sigma), systematic, so the filter cannot average it away. Added to the published covariance "
          "about the vertical (not in 6-axis mode). It changes with the attitude, so with "
          "mag_dip_corrects_tilt the home dip's error walks by this per square root of a radian turned: "
          "0 (an exact calibration) makes the dip an absolute tilt reference. Default: a residual of "
          "about 1 % of the field indoors."},
         f.mag_heading_residual_deg, closed(0.0, 180.0));
  v.real({"gyro_bias_random_walk_dps_rts", "deg/s/sqrt(s)",
          "How fast the gyroscope bias wanders: the process "
          "noise of the filter's bias states."},
         f.gyro_bias_random_walk_dps_rts, closed(0.0, 1.0));
  v.real({"gyro_bias_initial_sigma_dps", "deg/s",
          "Uncertainty (1 sigma) of the gyroscope bias at start before any "
          "calibration (the MPU-9250 turn-on bias is up to +-5 deg/s)."},
         f.gyro_bias_initial_sigma_dps, positive(100.0));
  v.real({"gyro_rotation_noise_rad_rtrad", "rad/sqrt(rad)",
          "What the gyroscope's scale-factor and axis errors add to the attitude's uncertainty as the "
          "board turns: a random walk of this times the square root of the angle turned (rad). 0 for a "
          "gyroscope calibrated in scale and axes. Default: a MEMS gyroscope calibrated at the factory "
          "only; a larger value trusts the gyroscope less in fast turns."},
         f.gyro_rotation_noise_rad_rtrad, closed(0.0, 1.0));
  v.real({"gyro_scale_residual", "",
          "What the gyroscope's scale-factor and cross-axis errors are, 1 sigma per entry of its error "
          "matrix, as a fraction (0.01: 1 %). Systematic: the heading they turn while the board turns and "
          "no field corrects it (a magnetic disturbance, 6-axis mode) grows with the angle turned, and is "
          "added to the published covariance about the vertical; the estimate is unchanged. 0 for a "
          "gyroscope calibrated in scale and axes. Default: the MPU-9250 datasheet's tolerances (+-3 % "
          "scale, +-2 % cross-axis) taken as about 3 sigma; this product does not calibrate them."},
         f.gyro_scale_residual, closed(0.0, 0.2));
  v.section({"magnetic_rejection", "",
             "Ignoring magnetometer samples disturbed by nearby iron or magnets, so that "
             "heading survives them."},
            [&] { describe_magnetic_rejection(v, f.magnetic_rejection); });
  v.section({"accel_rejection", "",
             "Ignoring accelerometer samples dominated by linear acceleration (taps, "
             "vibration, manoeuvres), so that inclination survives them."},
            [&] { describe_accel_rejection(v, f.accel_rejection); });
  v.section({"rest_detection", "",
             "Detecting that the board is still, when the gyroscope bias can be measured "
             "directly."},
            [&] { describe_rest_detection(v, f.rest_detection); });
  v.section({"fault_detection", "",
             "Finding sensors that disagree with the others or stopped working, and "
             "leaving them out of the combination."},
            [&] { describe_fault_detection(v, f.fault_detection); });
}

template <class V>
void describe_sampler(V& v, SamplerConfig& s) {
  v.integer({"realtime_priority", "",
             "SCHED_FIFO priority of the sampling thread; 0 = normal scheduling. Refused "
             "priorities are logged and the service runs on."},
            s.realtime_priority, IntLimits{0, 99}, IntStyle::decimal);
  v.integer({"publisher_priority", "",
             "SCHED_FIFO priority of the thread that takes the sampler's records and "
             "writes them to DDS; below realtime_priority, so sampling always wins. 0 = "
             "normal scheduling. Raise it (e.g. 40) when other busy processes share the "
             "CPUs: it shortens the latency tail, at some CPU cost per wake-up."},
            s.publisher_priority, IntLimits{0, 98}, IntStyle::decimal);
  v.boolean({"lock_memory", "", "Lock the process in RAM (mlockall) so the sampling thread never waits for a page."},
            s.lock_memory);
  v.integer({"cpu", "", "CPU the sampling thread is pinned to; -1 = any."}, s.cpu, IntLimits{-1, 1023},
            IntStyle::decimal);
  v.integer({"publisher_cpu", "",
             "CPU the DDS publishing thread is pinned to; -1 = any. The same CPU as "
             "the sampler (cpu) makes each wake-up of it by the sampler (every cycle with "
             "publisher_wake: every_cycle, a late record's with paced) one on that CPU "
             "instead of one across CPUs, which is dearer, on virtual machines especially."},
            s.publisher_cpu, IntLimits{-1, 1023}, IntStyle::decimal);
  v.boolean({"data_ready_mode", "",
             "Wake on the reference sensor's data-ready interrupt (board.data_ready_gpio), "
             "one cycle per sample of that sensor, instead of a timer."},
            s.data_ready_mode);
  v.choice({"publisher_wake", "",
            "How the publishing thread learns of each record. paced: it sleeps on its own "
            "timer until the next record is due and the sampler wakes it only when that "
            "one is late, so most cycles pay no wake-up across threads (on virtual "
            "machines the dearest part of a cycle); a record waits at most about the "
            "95th percentile of the hand-off jitter. every_cycle: the sampler wakes it "
            "after every record, for the lowest latency."},
           s.publisher_wake, kPublisherWakes);
}

template <class V>
void describe_dds(V& v, DdsConfig& d) {
  v.integer({"domain_id", "", "DDS domain (ROS_DOMAIN_ID)."}, d.domain_id, IntLimits{0, 232}, IntStyle::decimal);
  v.text({"topic_prefix", "", "Prefix of every topic name; rt/ gives the ROS 2 names (rt/imu/data, ...)."},
         d.topic_prefix, TextRule::topic_prefix);
  v.text({"frame_id", "", "header.frame_id of every published message."}, d.frame_id, TextRule::no_space);
  v.boolean({"publish_raw", "", "Publish each sensor's calibrated sample on rt/imu{k}/data_raw."}, d.publish_raw);
  v.boolean({"publish_mag", "",
             "Publish the combined magnetic field on rt/imu/mag (and, with publish_raw, each "
             "sensor's on rt/imu{k}/mag_raw); false: no magnetometer topic at all."},
            d.publish_mag);
  v.real({"health_period_s", "s", "Period of the health topic."}, d.health_period_s, closed(0.1, 3600.0));
  v.section({"security", "",
             "DDS Security with Cyclone's builtin plugins (PKI-DH authentication, signed "
             "governance and permissions, AES-GCM crypto). Applies to every participant of the "
             "service and of imuctl echo/record given the same --config. Relative paths are "
             "relative to the config file's directory."},
            [&] {
              auto& s = d.security;
              v.boolean({"enabled", "",
                         "Authenticate, access-control and encrypt as the governance says; every "
                         "path below except plugin_directory is then required."},
                        s.enabled);
              v.text({"identity_ca", "",
                      "PEM certificate of the identity CA: only participants whose identity it "
                      "signed are accepted."},
                     s.identity_ca, TextRule::path);
              v.text({"identity_certificate", "",
                      "PEM identity certificate of this participant (signed by "
                      "identity_ca)."},
                     s.identity_certificate, TextRule::path);
              v.text({"private_key", "",
                      "PEM private key of identity_certificate (keep it readable by the service "
                      "only)."},
                     s.private_key, TextRule::path);
              v.text({"permissions_ca", "", "PEM certificate of the CA that signed governance and permissions."},
                     s.permissions_ca, TextRule::path);
              v.text({"governance", "", "S/MIME-signed governance XML (what is protected, join access control)."},
                     s.governance, TextRule::path);
              v.text({"permissions", "",
                      "S/MIME-signed permissions XML (which subject may publish/subscribe "
                      "what)."},
                     s.permissions, TextRule::path);
              v.text({"plugin_directory", "",
                      "Directory holding libdds_security_{auth,ac,crypto}.so; empty = the "
                      "libddsc0debian directory next to the libddsc in use."},
                     s.plugin_directory, TextRule::path);
            });
  v.section({"commands", "",
             "Control requests over DDS: <prefix>imu_fusion/command in, "
             "<prefix>imu_fusion/command_reply out; run like control-socket requests."},
            [&] {
              v.boolean({"enabled", "",
                         "Take requests from DDS. false: no command reader is created at all. Turn "
                         "on only with dds.security.enabled, or anyone on the network may send them."},
                        d.commands.enabled);
              v.names({"allow", "",
                       "The control commands a DDS request may run; any other gets a not_allowed "
                       "reply."},
                      d.commands.allow, control_command_names());
            });
}

template <class V>
void describe_control(V& v, ControlConfig& c) {
  v.text({"socket_path", "", "Unix socket imuctl talks to the service through."}, c.socket_path, TextRule::socket_path);
  v.text({"socket_group", "", "Group owning the socket; empty = the service's own group."}, c.socket_group,
         TextRule::group);
  v.integer({"socket_mode", "", "Permission bits of the socket, in octal like chmod."}, c.socket_mode,
            IntLimits{0, 0777}, IntStyle::octal);
  v.integer({"max_request_bytes", "bytes", "Largest request accepted on the socket."}, c.max_request_bytes,
            IntLimits{1024, 16777216}, IntStyle::decimal);
}

template <class V>
void describe_storage(V& v, StorageConfig& s) {
  v.text({"state_directory", "", "Where the service keeps its state (calibration, learned biases)."}, s.state_directory,
         TextRule::nonempty);
  v.text({"calibration_file", "", "Calibration store; a relative path is inside state_directory."}, s.calibration_file,
         TextRule::nonempty);
  v.real({"bias_save_period_s", "s", "How often learned gyroscope biases are saved; 0 = at shutdown only."},
         s.bias_save_period_s, closed(0.0, 86400.0));
}

template <class V>
void describe_logging(V& v, LoggingConfig& l) {
  v.choice({"level", "", "Least severe message logged."}, l.level, kLogLevels);
  v.integer({"rate_limit_per_s", "1/s",
             "How often per second one repeated message may be logged (the rest are "
             "counted and summarised); 0 = no limit."},
            l.rate_limit_per_s, IntLimits{0, 1000}, IntStyle::decimal);
}

template <class V>
void describe_config(V& v, Config& c) {
  v.section({"board", "", "The sensor board: how it is reached and where each sensor sits."},
            [&] { describe_board(v, c.board); });
  v.section({"fusion", "", "The estimator: rate, frame, noise figures and disturbance handling."},
            [&] { describe_fusion(v, c.fusion); });
  v.section({"sampler", "", "The real-time sampling thread."}, [&] { describe_sampler(v, c.sampler); });
  v.section({"dds", "", "Publishing on Cyclone DDS (ROS 2 compatible)."}, [&] { describe_dds(v, c.dds); });
  v.section({"control", "", "The control socket imuctl uses."}, [&] { describe_control(v, c.control); });
  v.section({"storage", "", "Files the service keeps."}, [&] { describe_storage(v, c.storage); });
  v.section({"logging", "", "Log output (to the journal under systemd)."}, [&] { describe_logging(v, c.logging); });
  v.section({"sim", "", "The simulated board, used when board.kind is simulated."},
            [&] { describe_sim(v, c.sim.params()); });
}

// The ranges of every key (the limits above) and the cross-key rules; throws ConfigError at
// the key's location. Defined in config_rules.cpp.
void check_config(Config& c, const Locator& at);

}  // namespace imu::daemon::config_detail
