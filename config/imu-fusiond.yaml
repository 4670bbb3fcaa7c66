# imu-fusiond configuration, installed as /etc/imu-fusion/imu-fusiond.yaml.
# Every key is shown with its default, so delete any you do not change: only board.sensors (each
# with a name) is required. Units are in the key names (_hz, _s, _m, _deg, _dps, _uT, _mps2).
# The key reference is config/README.md; `imu-fusiond --check-config FILE` validates a file.
# Sensors below: the thesis board, four MPU-9250 on TCA9548A channels 2, 4, 5, 7 in a 2x2 grid.

# The sensor board: how it is reached and where each sensor sits.
board:
  # Which board to read. simulated: the register-level simulated board driven by the sim section
  # (no hardware); linux_i2c: the real board on i2c_device. Default: linux_i2c. Allowed:
  # simulated, linux_i2c.
  kind: linux_i2c
  # Linux I2C adapter (i2c-dev) the board is connected to. Default: /dev/i2c-1. Allowed: non-empty
  # text.
  i2c_device: /dev/i2c-1
  # I2C clock of the adapter. Linux sets it in the device tree (e.g.
  # dtparam=i2c_arm_baudrate=400000 on a Raspberry Pi); the service budgets the sampling cycle
  # with it and the simulated bus times transfers with it. Unit: Hz. Default: 400000. Allowed:
  # 100000, 400000.
  bus_speed_hz: 400000
  # The SCL the adapter actually produces as a share of bus_speed_hz, for the bus budget. A
  # Raspberry Pi divides its VPU core clock, which scales: 400 kHz was measured as 250 kHz (0.625)
  # on a Pi 3, and a Pi 4 halved it (0.5). 1 for a measured nominal clock (e.g. a fixed
  # core_freq). Default: 0.625. Allowed: > 0 and <= 1.
  bus_speed_ratio: 0.625
  # Fixed cost of one bus transfer beyond its wire time (the ioctl, the adapter's set-up and
  # completion interrupt, the wake-up), for the bus budget; a cycle makes one transfer per mux
  # select, accel/gyro burst and magnetometer read. Compare imuctl status's bus time with its
  # model to measure it. Unit: us. Default: 100. Allowed: 0 to 10000.
  bus_transfer_overhead_us: 100
  # How long one transfer may take before the adapter gives up (I2C_TIMEOUT, whole 10 ms units,
  # rounded up); a slave holding SDA costs this much per transfer. 0 = derived from
  # fusion.rate_hz: half the period, at least 10 ms (the kernel's default is 1000). Unit: ms.
  # Default: 0. Allowed: 0 to 1000.
  i2c_timeout_ms: 0
  # TCA9548A I2C multiplexer in front of the sensors.
  mux:
    # The sensors sit behind the multiplexer. false: all on the adapter directly, told apart by
    # address alone (so at most two, 0x68 and 0x69). Default: true. Allowed: true, false.
    enabled: true
    # 7-bit I2C address of the multiplexer (0x70 plus the A2..A0 straps). Default: 0x70. Allowed:
    # 0x70 to 0x77.
    address: 0x70
    # GPIO wired to the multiplexer's active-low RESET, pulsed to recover a stuck bus.
    reset_gpio:
      # GPIO chip: a name in /dev (gpiochip0) or a full path. Default: gpiochip0. Allowed:
      # non-empty text.
      chip: gpiochip0
      # Line offset on the chip; -1 = not connected. Default: -1. Allowed: -1 to 1023.
      line: -1
  # GPIO wired to the INT (data ready) pin of one sensor, the reference whose samples pace the
  # loop (sampler.data_ready_mode); the other sensors are read each cycle and their sample times
  # taken from their own grids.
  data_ready_gpio:
    # GPIO chip: a name in /dev (gpiochip0) or a full path. Default: gpiochip0. Allowed: non-empty
    # text.
    chip: gpiochip0
    # Line offset on the chip; -1 = not connected. Default: -1. Allowed: -1 to 1023.
    line: -1
    # The sensor (board.sensors index) whose INT pin is on the line. Default: 0. Allowed: 0 to 7.
    sensor: 0
    # How the INT pins drive the line: push_pull (a line of its own) or open_drain (needs a
    # pull-up; a shared line needs it). Default: push_pull. Allowed: push_pull, open_drain.
    drive: push_pull
    # The INT pins' active level: active_high (rising edges) or active_low (falling edges; a
    # shared open-drain line needs it). Default: active_high. Allowed: active_high, active_low.
    polarity: active_high
    # Every sensor's INT pin is on this line (tied together): only the reference's interrupt is
    # enabled; needs drive open_drain and polarity active_low. Default: false. Allowed: true,
    # false.
    shared: false
  # How old each sample is at its timestamp, for every sensor (a sensor's own timing overrides
  # it). The estimator allows for these ages; set them for a recording from another IMU, or one
  # whose timestamps are taken elsewhere. To find a recording's delay: cross-correlate the
  # gyroscope against the truth's angular rate (the lag of the peak), or the accelerometer's tilt
  # against the gyro-integrated tilt.
  timing:
    # Age of a gyroscope sample at its timestamp: for an MPU-9250 its DLPF's group delay plus half
    # the period the registers hold a sample for (0.5 ms at the 1 kHz output rate the sampler
    # sets; none for the data-ready reference, read as its sample appears). null = the datasheet's
    # delay for board.sensors[].dlpf_hz (5.9 ms at 41 Hz, so 6.4 ms; no delay on a simulated board
    # with sim.chip_timing instantaneous, so 0.5 ms), and the hold's spread (a period over
    # sqrt(12)) makes the rate's change rate noise; a written delay carries no spread. Unit: s.
    # Default: null. Allowed: 0 to 0.5, or null.
    gyro_delay_s: null
    # Age of an accelerometer sample at its timestamp: its A_DLPF group delay plus half the period
    # the registers hold a sample for (0.5 ms at the 1 kHz output rate the sampler sets; none for
    # the data-ready reference, read as its sample appears). null = the datasheet's delay for
    # board.sensors[].dlpf_hz (4.88 ms at 41 Hz, the accelerometer's 44.8 Hz row, so 5.38 ms; no
    # delay on a simulated board with sim.chip_timing instantaneous, so 0.5 ms). Unit: s. Default:
    # null. Allowed: 0 to 0.5, or null.
    accel_delay_s: null
    # Age of a magnetometer sample when it is read. null = 10 ms for a real AK8963 (half its 100
    # Hz period, its conversion and the read), 5 ms (half the period) on the simulated board.
    # Unit: s. Default: null. Allowed: 0 to 0.5, or null.
    mag_age_s: null
  # The sensors, in order: sensor k is the k-th entry (0-based). Required. Allowed: 1 to 8
  # entries.
  sensors:
    # Name of the sensor in status, logs and health topics; unique on the board. Required.
    # Allowed: 1 to 32 characters from A-Z a-z 0-9 _ -.
    - name: imu0
      # Position of the sensor in the board frame (the lever arm used to combine the
      # accelerometers). Unit: m. Default: [0, 0, 0]. Allowed: each -10 to 10.
      position_m: [0, 0, 0]
      # Orientation of the sensor's axes in the board frame, [yaw, pitch, roll]:
      # R_board_from_sensor = Rz(yaw)·Ry(pitch)·Rx(roll). Unit: deg. Default: [0, 0, 0].
      # Allowed: each -360 to 360.
      rotation_deg: [0, 0, 0]
      # Multiplexer channel the sensor is on; unique when the multiplexer is enabled. The default
      # depends on the entry's position: 2, 4, 5, 7 (the thesis board), then 0, 1, 3, 6. Default:
      # 2. Allowed: 0 to 7.
      mux_channel: 2
      # 7-bit I2C address of the MPU-9250: 0x68 with AD0 low, 0x69 with AD0 high. Default: 0x68.
      # Allowed: 0x68, 0x69.
      address: 0x68
      # Read the AK8963 magnetometer in the MPU-9250; false for a chip without one (MPU-6500) or
      # with a broken one. Default: true. Allowed: true, false.
      magnetometer: true
      # Gyroscope full scale (GYRO_FS_SEL). At 2000 fast motion does not clip and the resolution
      # (0.061 deg/s per LSB) is still below the noise. Unit: deg/s. Default: 2000. Allowed: 250,
      # 500, 1000, 2000.
      gyro_range_dps: 2000
      # Accelerometer full scale (ACCEL_FS_SEL). 8 g leaves headroom for taps and vibration, which
      # clip at 2 or 4 g and then bias the attitude; its resolution (0.24 mg per LSB) is ten times
      # below the noise. Unit: g. Default: 8. Allowed: 2, 4, 8, 16.
      accel_range_g: 8
      # Digital low-pass bandwidth of gyroscope and accelerometer (DLPF_CFG and A_DLPF_CFG). Keep
      # it below half of fusion.rate_hz against aliasing: 41 for 100 Hz, 92 for 200 Hz, 184 for
      # 500 Hz. The estimator allows for the filter's group delay (datasheet: 5.9 ms at 41 Hz); so
      # do the simulated chips, unless sim.chip_timing is instantaneous. Unit: Hz. Default: 41.
      # Allowed: 5, 10, 20, 41, 92, 184, 250.
      dlpf_hz: 41
      # This sensor's noise figures, replacing the fusion.* datasheet values (e.g. measured with
      # imuctl allan); null = use fusion.*.
      noise:
        # Gyroscope white-noise density. Unit: deg/s/sqrt(Hz). Default: null. Allowed: > 0 and <=
        # 1, or null.
        gyro_noise_density_dps_rthz: null
        # Accelerometer white-noise density. Unit: ug/sqrt(Hz). Default: null. Allowed: > 0 and <=
        # 10000, or null.
        accel_noise_density_ug_rthz: null
        # Magnetometer noise per sample (1 sigma). Unit: uT. Default: null. Allowed: > 0 and <=
        # 100, or null.
        mag_noise_uT: null
      # This sensor's sample ages, replacing board.timing (e.g. for a recording from another IMU);
      # null = use board.timing.
      timing:
        # Age of a gyroscope sample at its timestamp: for an MPU-9250 its DLPF's group delay plus
        # half the period the registers hold a sample for (0.5 ms at the 1 kHz output rate the
        # sampler sets; none for the data-ready reference, read as its sample appears). null =
        # board.timing's, and where that is null too the datasheet's delay for
        # board.sensors[].dlpf_hz (5.9 ms at 41 Hz, so 6.4 ms; no delay on a simulated board with
        # sim.chip_timing instantaneous, so 0.5 ms), and the hold's spread (a period over
        # sqrt(12)) makes the rate's change rate noise; a written delay carries no spread. Unit:
        # s. Default: null. Allowed: 0 to 0.5, or null.
        gyro_delay_s: null
        # Age of an accelerometer sample at its timestamp: its A_DLPF group delay plus half the
        # period the registers hold a sample for (0.5 ms at the 1 kHz output rate the sampler
        # sets; none for the data-ready reference, read as its sample appears). null =
        # board.timing's, and where that is null too the datasheet's delay for
        # board.sensors[].dlpf_hz (4.88 ms at 41 Hz, the accelerometer's 44.8 Hz row, so 5.38 ms;
        # no delay on a simulated board with sim.chip_timing instantaneous, so 0.5 ms). Unit: s.
        # Default: null. Allowed: 0 to 0.5, or null.
        accel_delay_s: null
        # Age of a magnetometer sample when it is read. null = board.timing's, and where that is
        # null too 10 ms for a real AK8963 (half its 100 Hz period, its conversion and the read),
        # 5 ms (half the period) on the simulated board. Unit: s. Default: null. Allowed: 0 to
        # 0.5, or null.
        mag_age_s: null
    - name: imu1
      position_m: [0.0254, 0, 0]
      rotation_deg: [0, 0, 0]
      mux_channel: 4
      address: 0x68
      magnetometer: true
      gyro_range_dps: 2000
      accel_range_g: 8
      dlpf_hz: 41
      noise:
        gyro_noise_density_dps_rthz: null
        accel_noise_density_ug_rthz: null
        mag_noise_uT: null
      timing:
        gyro_delay_s: null
        accel_delay_s: null
        mag_age_s: null
    - name: imu2
      position_m: [0, 0.03556, 0]
      rotation_deg: [0, 0, 0]
      mux_channel: 5
      address: 0x68
      magnetometer: true
      gyro_range_dps: 2000
      accel_range_g: 8
      dlpf_hz: 41
      noise:
        gyro_noise_density_dps_rthz: null
        accel_noise_density_ug_rthz: null
        mag_noise_uT: null
      timing:
        gyro_delay_s: null
        accel_delay_s: null
        mag_age_s: null
    - name: imu3
      position_m: [0.0254, 0.03556, 0]
      rotation_deg: [0, 0, 0]
      mux_channel: 7
      address: 0x68
      magnetometer: true
      gyro_range_dps: 2000
      accel_range_g: 8
      dlpf_hz: 41
      noise:
        gyro_noise_density_dps_rthz: null
        accel_noise_density_ug_rthz: null
        mag_noise_uT: null
      timing:
        gyro_delay_s: null
        accel_delay_s: null
        mag_age_s: null

# The estimator: rate, frame, noise figures and disturbance handling.
fusion:
  # Output rate of the filter, and the rate the sensors are sampled at. Fractional rates are fine
  # (a replayed recording's rate). Unit: Hz. Default: 100. Allowed: 50 to 1000.
  rate_hz: 100
  # World frame of the published attitude: enu (x east, y north, z up) or ned (x north, y east, z
  # down). Default: enu. Allowed: enu, ned.
  world_frame: enu
  # Fuse the magnetometers. false: 6-axis attitude whose heading drifts freely, for places with no
  # usable magnetic field. Default: true. Allowed: true, false.
  use_magnetometer: true
  # What the filter may assume about the board's linear motion. free: nothing (it may drive away);
  # linear acceleration is told from gravity by a low-pass. bounded: its horizontal velocity and
  # position stay near zero (hand-held, on a gimbal or a swaying mast): sway is told from tilt by
  # the velocity and displacement it would build up. auto: the output follows bounded until the
  # motion goes beyond travel_sigma, then free for travel_hold_s (one filter's cost a sample while
  # bounded is followed, two while free is: travel_replay_s). On the simulated board bounded and
  # auto more than halve the error in moderate motion; in slow travel bounded is worse than free
  # and auto as good. See fusion/motion_switching_ekf.hpp. Default: auto. Allowed: free, bounded,
  # auto.
  motion_model: auto
  # With motion_model bounded or auto: how far the horizontal velocity strays from zero (1 sigma).
  # Under bounded, a velocity beyond 8 sigma is taken for travel, not sway, and forgotten. Unit:
  # m/s. Default: 0.5. Allowed: > 0 and <= 100.
  bounded_velocity_sigma_mps: 0.5
  # With motion_model bounded or auto: how far the board strays horizontally from where it was (1
  # sigma). Under bounded, a displacement beyond 8 sigma is taken for travel and forgotten. Unit:
  # m. Default: 0.5. Allowed: > 0 and <= 1000.
  bounded_position_sigma_m: 0.5
  # With motion_model auto: a velocity or displacement beyond this many bounded_*_sigma is travel,
  # and the output follows the free model. 3 is the lowest that no simulated sway reached (2.5
  # did). Unit: sigma. Default: 3. Allowed: 1 to 100.
  travel_sigma: 3
  # With motion_model auto: after travel, the output follows the free model until this long has
  # passed without more. Unit: s. Default: 60. Allowed: 0 to 86400.
  travel_hold_s: 60
  # With motion_model auto: while the output follows bounded, the free model does not run; at
  # travel it starts from bounded's state of between this and twice this long before and catches
  # up on the samples since (kept in memory: 2 x this x rate_hz). 0: both models run on every
  # sample, twice the cost. Unit: s. Default: 30. Allowed: 0 to 60.
  travel_replay_s: 30
  # Gyroscope white-noise density of one sensor (MPU-9250 datasheet: 0.01). Unit: deg/s/sqrt(Hz).
  # Default: 0.01. Allowed: > 0 and <= 1.
  gyro_noise_density_dps_rthz: 0.01
  # Accelerometer white-noise density of one sensor (MPU-9250 datasheet: 300). Unit: ug/sqrt(Hz).
  # Default: 300. Allowed: > 0 and <= 10000.
  accel_noise_density_ug_rthz: 300
  # Magnetometer noise of one sensor per sample, 1 sigma (AK8963: about 0.6). Unit: uT. Default:
  # 0.6. Allowed: > 0 and <= 100.
  mag_noise_uT: 0.6
  # Uncertainty (1 sigma) of the magnetometer's age (board.timing.mag_age_s) against the
  # gyroscope's time: the filter learns the age's error from the field's heading and dip while the
  # field turns, and its uncertainty is in the published covariance (a free-running AK8963: half
  # its 10 ms period). 0: the age is taken as exact. Unit: s. Default: 0.005. Allowed: 0 to 0.05.
  mag_age_sigma_s: 0.005
  # Uncertainty (1 sigma) of the accelerometer's delay (board.timing.accel_delay_s) against the
  # gyroscope's time: in the bounded motion model the filter learns the delay's error from the
  # velocity that a specific force turned with the attitude of another instant gives. 0.003: a
  # delay known to its DLPF row, or measured to a few ms. 0: the delay is taken as exact. Unit: s.
  # Default: 0.003. Allowed: 0 to 0.05.
  accel_delay_sigma_s: 0.003
  # Take a field identical on all three axes to the previous one for the last measurement sent
  # again, and skip it: for recordings of IMUs that repeat their field between measurements.
  # false: every field is a measurement, as the drivers mark them (the AK8963's data-ready); a
  # magnetometer quieter than one LSB repeats for real. Default: false. Allowed: true, false.
  mag_skip_repeated: false
  # Use the field's dip as a tilt reference: the filter estimates the home field's dip and
  # corrects the tilt across the field by the dip it measures, while the field is the home field
  # and undisturbed. Its worth is the calibration's (mag_heading_residual_deg). false: the field
  # corrects the heading and the gyro bias only, never the tilt. Default: true. Allowed: true,
  # false.
  mag_dip_corrects_tilt: true
  # What the accelerometer calibration leaves of the combined accelerometer's bias (1 sigma per
  # axis): a tilt error of this over g that no measurement reveals. It is added to the published
  # covariance (rt/imu/data orientation_covariance) and changes no estimate. Default: a six-face
  # calibration and a few degrees C of drift; an uncalibrated MPU-9250 is nearer 0.3. Unit: m/s^2.
  # Default: 0.03. Allowed: 0 to 10.
  accel_bias_residual_mps2: 0.03
  # What the magnetometer calibration and the surroundings leave of the field's direction error (1
  # sigma), systematic, so the filter cannot average it away. Added to the published covariance
  # about the vertical (not in 6-axis mode). It changes with the attitude, so with
  # mag_dip_corrects_tilt the home dip's error walks by this per square root of a radian turned: 0
  # (an exact calibration) makes the dip an absolute tilt reference. Default: a residual of about
  # 1 % of the field indoors. Unit: deg. Default: 1. Allowed: 0 to 180.
  mag_heading_residual_deg: 1
  # How fast the gyroscope bias wanders: the process noise of the filter's bias states. Unit:
  # deg/s/sqrt(s). Default: 0.0005. Allowed: 0 to 1.
  gyro_bias_random_walk_dps_rts: 0.0005
  # Uncertainty (1 sigma) of the gyroscope bias at start before any calibration (the MPU-9250
  # turn-on bias is up to +-5 deg/s). Unit: deg/s. Default: 3. Allowed: > 0 and <= 100.
  gyro_bias_initial_sigma_dps: 3
  # What the gyroscope's scale-factor and axis errors add to the attitude's uncertainty as the
  # board turns: a random walk of this times the square root of the angle turned (rad). 0 for a
  # gyroscope calibrated in scale and axes. Default: a MEMS gyroscope calibrated at the factory
  # only; a larger value trusts the gyroscope less in fast turns. Unit: rad/sqrt(rad). Default:
  # 0.001. Allowed: 0 to 1.
  gyro_rotation_noise_rad_rtrad: 0.001
  # What the gyroscope's scale-factor and cross-axis errors are, 1 sigma per entry of its error
  # matrix, as a fraction (0.01: 1 %). Systematic: the heading they turn while the board turns and
  # no field corrects it (a magnetic disturbance, 6-axis mode) grows with the angle turned, and is
  # added to the published covariance about the vertical; the estimate is unchanged. 0 for a
  # gyroscope calibrated in scale and axes. Default: the MPU-9250 datasheet's tolerances (+-3 %
  # scale, +-2 % cross-axis) taken as about 3 sigma; this product does not calibrate them.
  # Default: 0.01. Allowed: 0 to 0.2.
  gyro_scale_residual: 0.01
  # Ignoring magnetometer samples disturbed by nearby iron or magnets, so that heading survives
  # them.
  magnetic_rejection:
    # Reject disturbed magnetometer samples (norm, dip and innovation gate). false: every field
    # sample corrects the heading. Default: true. Allowed: true, false.
    enabled: true
    # A field whose magnitude (low-passed) differs more than this percentage from the learned
    # field magnitude is disturbed. Unit: %. Default: 6. Allowed: > 0 and <= 100.
    norm_tolerance_percent: 6
    # A sample whose dip angle differs more than this from the learned dip is disturbed. Unit:
    # deg. Default: 10. Allowed: > 0 and <= 90.
    dip_tolerance_deg: 10
    # The field must look undisturbed this long before it is fused again. Unit: s. Default: 0.5.
    # Allowed: 0 to 60.
    min_undisturbed_time_s: 0.5
    # A disturbed field that stays the same this long is accepted as the new reference (the
    # environment changed). Unit: s. Default: 20. Allowed: > 0 and <= 3600.
    max_rejection_time_s: 20
    # A refused field is fitted, over the attitudes the gyroscope holds, for an offset fixed to
    # the board (a magnet, a steel part or a current attached to it: a new hard iron); an offset
    # that explains the refused field and gives back the Earth field is taken out of every
    # reading. This is the fit's memory: how long the gyro-held heading is trusted. 0: no offset
    # is tracked. Unit: s. Default: 10. Allowed: 0 to 600.
    offset_window_s: 10
  # Ignoring accelerometer samples dominated by linear acceleration (taps, vibration, manoeuvres),
  # so that inclination survives them.
  accel_rejection:
    # Reject accelerometer samples that are not mostly gravity (norm and innovation gate). false:
    # every sample corrects the tilt. Default: true. Allowed: true, false.
    enabled: true
    # A specific force (low-passed, in the world frame) whose magnitude differs more than this
    # from gravity is rejected. Unit: m/s^2. Default: 3. Allowed: > 0 and <= 50.
    norm_tolerance_mps2: 3
    # Refused this long without a break, the accelerometer is trusted again: the tilt is relearned
    # from it and the gyroscope bias uncertainty reset (the filter was sure of a wrong tilt).
    # Counted in the reset counter. Unit: s. Default: 10. Allowed: > 0 and <= 3600.
    max_rejection_time_s: 10
  # Detecting that the board is still, when the gyroscope bias can be measured directly.
  rest_detection:
    # Detect rest and update the gyroscope biases from it. Default: true. Allowed: true, false.
    enabled: true
    # Largest bias-corrected rotation rate that counts as rest. Unit: deg/s. Default: 2. Allowed:
    # > 0 and <= 90.
    gyro_threshold_dps: 2
    # Largest deviation of the accelerometer from its recent mean that counts as rest. Unit:
    # m/s^2. Default: 0.5. Allowed: > 0 and <= 50.
    accel_threshold_mps2: 0.5
    # How long both must hold before the board is at rest. Unit: s. Default: 1.5. Allowed: > 0 and
    # <= 60.
    min_duration_s: 1.5
  # Finding sensors that disagree with the others or stopped working, and leaving them out of the
  # combination.
  fault_detection:
    # Vote the sensors against each other and exclude outliers (needs 3 or more sensors to tell
    # which one is wrong). Default: true. Allowed: true, false.
    enabled: true
    # A gyroscope further than this from the consensus is excluded. Unit: deg/s. Default: 3.
    # Allowed: > 0 and <= 1000.
    gyro_tolerance_dps: 3
    # An accelerometer further than this from the consensus (after lever-arm correction) is
    # excluded. Unit: m/s^2. Default: 1. Allowed: > 0 and <= 100.
    accel_tolerance_mps2: 1
    # A magnetometer further than this from the consensus is excluded. Unit: uT. Default: 15.
    # Allowed: > 0 and <= 1000.
    mag_tolerance_uT: 15
    # The fusion's vote: this many consecutive bit-identical gyroscope (or accelerometer) samples
    # = that channel is stuck and left out. (Separately the sampler fails a chip whose 14 data
    # bytes read the same frozen_read_limit times running.) Default: 10. Allowed: 2 to 10000.
    stuck_sample_count: 10
    # Consecutive failed bus transfers before a sensor is declared failed. Default: 3. Allowed: 1
    # to 1000.
    error_limit: 3
    # This many consecutive reads returning the very same 14 data bytes = the chip's registers are
    # frozen: it is failed and re-initialised (reset), not resumed. Noise makes two equal bursts
    # practically impossible at the chip's 1 kHz output; 4 = within 50 ms at 100 Hz. Only for a
    # chip whose bytes changed in most reads before: one quieter than one LSB (at rest) repeats
    # for real. Default: 4. Allowed: 2 to 1000.
    frozen_read_limit: 4
    # A failed sensor is re-initialised after this long, then after twice as long each time it
    # fails again, up to retry_max_s; also the first back-off of the multiplexer's RESET. Unit: s.
    # Default: 1. Allowed: > 0 and <= 3600.
    retry_period_s: 1
    # The longest wait between re-initialisations of a failed sensor (and between RESETs of a hung
    # multiplexer); at least retry_period_s. Unit: s. Default: 30. Allowed: > 0 and <= 86400.
    retry_max_s: 30
    # A sensor that fails again sooner than this after coming back (a flapping connector) keeps
    # doubling its wait; one that stayed up this long starts again from retry_period_s. Unit: s.
    # Default: 10. Allowed: 0 to 86400.
    retry_stable_s: 10
    # How long an excluded sensor must agree with the others before it is fused again. Unit: s.
    # Default: 1. Allowed: 0 to 3600.
    recovery_time_s: 1

# The real-time sampling thread.
sampler:
  # SCHED_FIFO priority of the sampling thread; 0 = normal scheduling. Refused priorities are
  # logged and the service runs on. Default: 50. Allowed: 0 to 99.
  realtime_priority: 50
  # SCHED_FIFO priority of the thread that takes the sampler's records and writes them to DDS;
  # below realtime_priority, so sampling always wins. 0 = normal scheduling. Raise it (e.g. 40)
  # when other busy processes share the CPUs: it shortens the latency tail, at some CPU cost per
  # wake-up. Default: 0. Allowed: 0 to 98.
  publisher_priority: 0
  # Lock the process in RAM (mlockall) so the sampling thread never waits for a page. Default:
  # true. Allowed: true, false.
  lock_memory: true
  # CPU the sampling thread is pinned to; -1 = any. Default: -1. Allowed: -1 to 1023.
  cpu: -1
  # CPU the DDS publishing thread is pinned to; -1 = any. The same CPU as the sampler (cpu) makes
  # each wake-up of it by the sampler (every cycle with publisher_wake: every_cycle, a late
  # record's with paced) one on that CPU instead of one across CPUs, which is dearer, on virtual
  # machines especially. Default: -1. Allowed: -1 to 1023.
  publisher_cpu: -1
  # Wake on the reference sensor's data-ready interrupt (board.data_ready_gpio), one cycle per
  # sample of that sensor, instead of a timer. Default: false. Allowed: true, false.
  data_ready_mode: false
  # How the publishing thread learns of each record. paced: it sleeps on its own timer until the
  # next record is due and the sampler wakes it only when that one is late, so most cycles pay no
  # wake-up across threads (on virtual machines the dearest part of a cycle); a record waits at
  # most about the 95th percentile of the hand-off jitter. every_cycle: the sampler wakes it after
  # every record, for the lowest latency. Default: paced. Allowed: paced, every_cycle.
  publisher_wake: paced

# Publishing on Cyclone DDS (ROS 2 compatible).
dds:
  # DDS domain (ROS_DOMAIN_ID). Default: 0. Allowed: 0 to 232.
  domain_id: 0
  # Prefix of every topic name; rt/ gives the ROS 2 names (rt/imu/data, ...). Default: rt/.
  # Allowed: A-Z a-z 0-9 _ / (not starting with /), may be empty.
  topic_prefix: rt/
  # header.frame_id of every published message. Default: imu_link. Allowed: non-empty text without
  # spaces.
  frame_id: imu_link
  # Publish each sensor's calibrated sample on rt/imu{k}/data_raw. Default: true. Allowed: true,
  # false.
  publish_raw: true
  # Publish the combined magnetic field on rt/imu/mag (and, with publish_raw, each sensor's on
  # rt/imu{k}/mag_raw); false: no magnetometer topic at all. Default: true. Allowed: true, false.
  publish_mag: true
  # Period of the health topic. Unit: s. Default: 1. Allowed: 0.1 to 3600.
  health_period_s: 1
  # DDS Security with Cyclone's builtin plugins (PKI-DH authentication, signed governance and
  # permissions, AES-GCM crypto). Applies to every participant of the service and of imuctl
  # echo/record given the same --config. Relative paths are relative to the config file's
  # directory.
  security:
    # Authenticate, access-control and encrypt as the governance says; every path below except
    # plugin_directory is then required. Default: false. Allowed: true, false.
    enabled: false
    # PEM certificate of the identity CA: only participants whose identity it signed are accepted.
    # Default: "". Allowed: a path (relative = to the config file's directory), or empty.
    identity_ca: ""
    # PEM identity certificate of this participant (signed by identity_ca). Default: "". Allowed:
    # a path (relative = to the config file's directory), or empty.
    identity_certificate: ""
    # PEM private key of identity_certificate (keep it readable by the service only). Default: "".
    # Allowed: a path (relative = to the config file's directory), or empty.
    private_key: ""
    # PEM certificate of the CA that signed governance and permissions. Default: "". Allowed: a
    # path (relative = to the config file's directory), or empty.
    permissions_ca: ""
    # S/MIME-signed governance XML (what is protected, join access control). Default: "". Allowed:
    # a path (relative = to the config file's directory), or empty.
    governance: ""
    # S/MIME-signed permissions XML (which subject may publish/subscribe what). Default: "".
    # Allowed: a path (relative = to the config file's directory), or empty.
    permissions: ""
    # Directory holding libdds_security_{auth,ac,crypto}.so; empty = the libddsc0debian directory
    # next to the libddsc in use. Default: "". Allowed: a path (relative = to the config file's
    # directory), or empty.
    plugin_directory: ""
  # Control requests over DDS: <prefix>imu_fusion/command in, <prefix>imu_fusion/command_reply
  # out; run like control-socket requests.
  commands:
    # Take requests from DDS. false: no command reader is created at all. Turn on only with
    # dds.security.enabled, or anyone on the network may send them. Default: false. Allowed: true,
    # false.
    enabled: false
    # The control commands a DDS request may run; any other gets a not_allowed reply. Default:
    # [status]. Allowed: any of calibrate, reload, reset_filter, sim_motion, status, version.
    allow: [status]

# The control socket imuctl uses.
control:
  # Unix socket imuctl talks to the service through. Default: /run/imu-fusion/control.sock.
  # Allowed: a path of 1 to 107 bytes.
  socket_path: /run/imu-fusion/control.sock
  # Group owning the socket; empty = the service's own group. Default: "". Allowed: a group name,
  # or empty.
  socket_group: ""
  # Permission bits of the socket, in octal like chmod. Default: 0660. Allowed: 0 to 0777.
  socket_mode: 0660
  # Largest request accepted on the socket. Unit: bytes. Default: 65536. Allowed: 1024 to
  # 16777216.
  max_request_bytes: 65536

# Files the service keeps.
storage:
  # Where the service keeps its state (calibration, learned biases). Default: /var/lib/imu-fusion.
  # Allowed: non-empty text.
  state_directory: /var/lib/imu-fusion
  # Calibration store; a relative path is inside state_directory. Default: calibration.yaml.
  # Allowed: non-empty text.
  calibration_file: calibration.yaml
  # How often learned gyroscope biases are saved; 0 = at shutdown only. Unit: s. Default: 600.
  # Allowed: 0 to 86400.
  bias_save_period_s: 600

# Log output (to the journal under systemd).
logging:
  # Least severe message logged. Default: info. Allowed: trace, debug, info, warn, error.
  level: info
  # How often per second one repeated message may be logged (the rest are counted and summarised);
  # 0 = no limit. Unit: 1/s. Default: 5. Allowed: 0 to 1000.
  rate_limit_per_s: 5

# The simulated board, used when board.kind is simulated.
sim:
  # Seed of every random process of the simulation (motion, noise, turn-on errors); the same seed
  # gives the same run. Default: 1. Allowed: 0 to 9223372036854775807.
  seed: 1
  # datasheet: the chips time their samples as real ones do (the MPU-9250's gyroscope and
  # accelerometer through their DLPF at the internal rate, with each row's bandwidth and group
  # delay, each on its own clock, errors.mpu_clock_error_percent off; the AK8963 on its own
  # oscillator, errors.mag_clock_error_percent off). instantaneous: every sample is the truth of
  # the instant it is latched. Default: datasheet. Allowed: datasheet, instantaneous.
  chip_timing: datasheet
  # How the simulated board moves.
  motion:
    # rest: still at initial_ypr_deg; rotation: smooth random rotation peaking at max_rate_dps;
    # translation: fixed attitude, random linear acceleration peaking at max_accel_mps2; combined:
    # both; tumble: a slow turn through all orientations (for calibration); spin: constant rate
    # max_rate_dps about spin_axis_board (a rate table). Default: rest. Allowed: rest, rotation,
    # translation, combined, tumble, spin.
    kind: rest
    # Attitude at start, [yaw, pitch, roll] of the board in the world (ENU). Unit: deg. Default:
    # [0, 0, 0]. Allowed: each -360 to 360.
    initial_ypr_deg: [0, 0, 0]
    # Peak rotation rate of rotation/combined (reached, not just bounded), and the rate of spin.
    # Unit: deg/s. Default: 100. Allowed: 0 to 2000.
    max_rate_dps: 100
    # Peak linear acceleration of the board origin in translation/combined. Unit: m/s^2. Default:
    # 2. Allowed: 0 to 150.
    max_accel_mps2: 2
    # Highest frequency of the random motion; its tones lie in [bandwidth/4, bandwidth]. Unit: Hz.
    # Default: 0.5. Allowed: > 0 and <= 50.
    bandwidth_hz: 0.5
    # The motion spins up smoothly from rest over this time; 0 = full motion at once. Unit: s.
    # Default: 1. Allowed: 0 to 600.
    ramp_s: 1
    # tumble: the time in which gravity and field sweep every direction of the board. Unit: s.
    # Default: 60. Allowed: > 0 and <= 3600.
    tumble_period_s: 60
    # spin: the axis in board axes at the start (normalised; [0, 0, 0] = z). Default: [0, 0, 1].
    # Allowed: each -1000 to 1000.
    spin_axis_board: [0, 0, 1]
  # The world the board is in.
  environment:
    # Earth's magnetic field in the world (ENU) frame; the default is central Europe, 49 uT with
    # 64 deg dip. Unit: uT. Default: [0, 21.5, -44]. Allowed: each -200 to 200.
    field_world_uT: [0, 21.5, -44]
    # Local gravity. Unit: m/s^2. Default: 9.80665. Allowed: 9 to 10.5.
    gravity_mps2: 9.80665
    # Die temperature at start. Unit: degC. Default: 25. Allowed: -40 to 85.
    temperature_degC: 25
    # Self-heating after power-on: the die warms by this much; 0 = constant temperature. Unit:
    # degC. Default: 0. Allowed: -50 to 50.
    temperature_warmup_degC: 0
    # Time constant of the warm-up. Unit: s. Default: 300. Allowed: > 0 and <= 100000.
    temperature_warmup_tau_s: 300
  # Error figures of every simulated MPU-9250; each sensor draws its own turn-on errors from them.
  # 0 turns an error off.
  errors:
    # Gyroscope white-noise density. Unit: deg/s/sqrt(Hz). Default: 0.01. Allowed: 0 to 1.
    gyro_noise_density_dps_rthz: 0.01
    # Gyroscope bias at power-on, uniform in +-this per axis. Unit: deg/s. Default: 5. Allowed: 0
    # to 100.
    gyro_turn_on_bias_dps: 5
    # Random walk of the gyroscope bias. Unit: deg/s/sqrt(s). Default: 0.0005. Allowed: 0 to 1.
    gyro_bias_random_walk_dps_rts: 0.0005
    # Gyroscope scale-factor error, a fraction, uniform in +-this. Default: 0. Allowed: 0 to 0.5.
    gyro_scale_error: 0
    # Accelerometer white-noise density. Unit: ug/sqrt(Hz). Default: 300. Allowed: 0 to 10000.
    accel_noise_density_ug_rthz: 300
    # Accelerometer bias, uniform in +-this per axis. Unit: m/s^2. Default: 0. Allowed: 0 to 10.
    accel_bias_mps2: 0
    # Accelerometer scale-factor error, a fraction, uniform in +-this. Default: 0. Allowed: 0 to
    # 0.5.
    accel_scale_error: 0
    # Axis misalignment, uniform in +-this per off-diagonal term. Unit: rad. Default: 0. Allowed:
    # 0 to 0.2.
    misalignment_rad: 0
    # Magnetometer white noise per sample, 1 sigma. Unit: uT. Default: 0.6. Allowed: 0 to 100.
    mag_noise_uT: 0.6
    # Hard-iron offset, uniform in +-this per axis. Unit: uT. Default: 0. Allowed: 0 to 1000.
    mag_hard_iron_uT: 0
    # Soft-iron distortion, uniform in +-this per (symmetric) matrix term. Default: 0. Allowed: 0
    # to 0.9.
    mag_soft_iron: 0
    # Random walk of the accelerometer bias. Unit: m/s^2/sqrt(s). Default: 0. Allowed: 0 to 1.
    accel_bias_random_walk_mps2_rts: 0
    # Gyroscope bias temperature coefficient, uniform in +-this per axis, times (T - 25 degC).
    # Unit: deg/s/degC. Default: 0. Allowed: 0 to 1.
    gyro_bias_tempco_dps_per_degC: 0
    # Frequency error of each AK8963's own oscillator, uniform in +-this per chip (chip_timing
    # datasheet only): the age of the field the host reads drifts. Unit: %. Default: 3. Allowed: 0
    # to 20.
    mag_clock_error_percent: 3
    # Frequency error of each MPU-9250's clock, uniform in +-this per chip (chip_timing datasheet
    # only; the datasheet allows +-1 %): the chips' sample grids drift against each other and
    # against the host. Unit: %. Default: 1. Allowed: 0 to 10.
    mpu_clock_error_percent: 1
  # Injected faults, each {sensor, kind, start_s, end_s, ...}; e.g. - {sensor: 2, kind: spikes,
  # start_s: 30, end_s: 40}. Allowed: 0 to 64 entries.
  # Each entry (keys shown with their defaults):
  #   # Index of the faulty sensor in board.sensors (0-based); -1 = every sensor (a shock, a
  #   # magnet near the board). Default: 0. Allowed: -1 to 7.
  #   - sensor: 0
  #     # disconnect: the sensor NACKs every transfer; stuck: its registers freeze; spikes:
  #     # occasional outliers on gyroscope and accelerometer; bias_step: the gyroscope bias jumps
  #     # by magnitude along direction; saturation: the gyroscope is driven beyond full scale;
  #     # bus_errors: transfers fail at rate magnitude; mag_disturbance: an extra magnetic field;
  #     # mux_hang: the TCA9548A stops answering until its RESET line is pulsed; stall: the bus
  #     # blocks once for magnitude s; clock_step: the wall clock (CLOCK_REALTIME) steps by
  #     # magnitude s (negative: backwards, as an NTP correction can); sda_held: the sensor's chip
  #     # holds SDA low (sensor -1: a device upstream of the mux), so every transfer while it is
  #     # connected takes the adapter's timeout (board.i2c_timeout_ms) and fails; adapter_timeout:
  #     # transfers to the sensor take that timeout and fail; arbitration_lost: they fail at once
  #     # with EAGAIN; zero_burst: its reads return all zeros with a good ACK; mux_corrupt: writes
  #     # to the TCA9548A open the channels of mask magnitude as well; transfer_shape: the adapter
  #     # refuses a read that is not a transfer's last message (EOPNOTSUPP), as i2c-bcm2835 does.
  #     # Default: disconnect. Allowed: disconnect, stuck, spikes, bias_step, saturation,
  #     # bus_errors, mag_disturbance, mux_hang, stall, clock_step, sda_held, adapter_timeout,
  #     # arbitration_lost, zero_burst, mux_corrupt, transfer_shape.
  #     kind: disconnect
  #     # When the fault begins, seconds since start (active for start_s <= t < end_s). Unit: s.
  #     # Default: 0. Allowed: 0 to 1000000000.
  #     start_s: 0
  #     # When it ends, seconds since start; omitted or .inf = never. Unit: s. Default: .inf.
  #     # Allowed: > 0, or .inf.
  #     end_s: .inf
  #     # Size by kind, 0 = the kind's default: spikes gyroscope spike rad/s (10); bias_step rad/s
  #     # (0.05); saturation extra rate rad/s (50); mag_disturbance field at the board origin uT
  #     # (20); bus_errors failure rate 0 to 1; stall how long the bus blocks, s (0.05);
  #     # clock_step wall-clock step, s (3600), the only kind that may be negative; mux_hang none
  #     # (until the RESET line is pulsed); adapter_timeout, arbitration_lost failure rate 0 to 1
  #     # (1); mux_corrupt the channel mask 1 to 255 (255). Default: 0. Allowed: -1000000 to
  #     # 1000000.
  #     magnitude: 0
  #     # spikes: accelerometer spike size; 0 = default (50). Unit: m/s^2. Default: 0. Allowed: 0
  #     # to 10000.
  #     accel_magnitude_mps2: 0
  #     # spikes: chance that a sample carries a spike; 0 = default (0.02). Default: 0. Allowed: 0
  #     # to 1.
  #     probability: 0
  #     # bias_step, saturation: direction in sensor axes; mag_disturbance: direction of the
  #     # uniform field (world axes) or of the dipole moment (board axes). Normalised when used.
  #     # Default: [1, 0, 0]. Allowed: each -1000 to 1000.
  #     direction: [1, 0, 0]
  #     # mag_disturbance: [0, 0, 0] = a uniform field in the world frame; otherwise a dipole
  #     # fixed to the board at this point (board frame), different at each sensor. Unit: m.
  #     # Default: [0, 0, 0]. Allowed: each -10 to 10.
  #     source_position_m: [0, 0, 0]
  faults: []
