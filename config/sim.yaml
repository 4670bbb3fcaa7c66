# The thesis board on the register-level simulated bus: four MPU-9250 behind a TCA9548A on
# channels 2, 4, 5, 7, in a 2x2 grid one inch by 1.4 inch. Used by tools/quickstart and the tests.
#   imu-fusiond --config config/sim.yaml
# Every key not written here has its default (config/README.md, config/imu-fusiond.yaml).
# Paths (control.socket_path, storage.state_directory) are the installed ones; the quick start
# and the tests override them on the command line.

board:
  kind: simulated
  mux:
    enabled: true
    address: 0x70
  sensors:                          # sensor k = k-th entry
    - name: imu0
      position_m: [0, 0, 0]
      rotation_deg: [0, 0, 0]       # [yaw, pitch, roll]
      mux_channel: 2
    - name: imu1
      position_m: [0.0254, 0, 0]
      rotation_deg: [0, 0, 0]
      mux_channel: 4
    - name: imu2
      position_m: [0, 0.03556, 0]
      rotation_deg: [0, 0, 0]
      mux_channel: 5
    - name: imu3
      position_m: [0.0254, 0.03556, 0]
      rotation_deg: [0, 0, 0]
      mux_channel: 7

fusion:
  rate_hz: 100
  world_frame: enu
  # The simulated chips below are not calibrated: their accelerometer bias (+-0.1 m/s^2 per
  # axis) and misalignment (5 mrad) leave about 0.04 m/s^2 on the mean of four, and the tilt
  # error that gives turns into about 0.5 deg of heading through the field's 64 deg dip.
  accel_bias_residual_mps2: 0.04
  mag_heading_residual_deg: 0.5
  # Their gyroscopes' scale (+-1 %) and axis (+-5 mrad) errors, uniform: 0.4 % RMS per entry of
  # one chip's error matrix (the filter takes the share the mean of four keeps).
  gyro_scale_residual: 0.004

sim:
  seed: 2021
  # A hand-held board turned about at moderate rates: every axis of the attitude moves.
  motion:
    kind: rotation
    initial_ypr_deg: [30, 0, 0]
    max_rate_dps: 45
    bandwidth_hz: 0.2
  environment:
    field_world_uT: [0, 21.5, -44]  # 49 uT, 64 deg dip
    gravity_mps2: 9.80665
  # Datasheet-typical MPU-9250 errors, so the filter has real biases to estimate.
  errors:
    gyro_noise_density_dps_rthz: 0.01
    gyro_turn_on_bias_dps: 2.0
    gyro_bias_random_walk_dps_rts: 0.0005
    gyro_scale_error: 0.01
    accel_noise_density_ug_rthz: 300
    accel_bias_mps2: 0.1
    accel_scale_error: 0.01
    misalignment_rad: 0.005
    mag_noise_uT: 0.6
    # No iron, so an uncalibrated run shows a true heading; e.g. 25 and 0.05 exercise
    # `imuctl calibrate mag`.
    mag_hard_iron_uT: 0
    mag_soft_iron: 0
  # Injected faults ({sensor, kind, start_s, end_s, magnitude}); none in the quick start. E.g.
  #   - {sensor: 3, kind: spikes, start_s: 30, end_s: 40, magnitude: 5}
  #   - {sensor: 1, kind: disconnect, start_s: 60, end_s: 70}
  faults: []
