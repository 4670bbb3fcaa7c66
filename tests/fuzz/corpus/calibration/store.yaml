# imu-fusiond calibration store
format: imu-fusion-calibration
version: 1
sensors:
  - key: /dev/i2c-1:mux0x70:ch2:0x68
    name: imu0
    updated_utc: 2026-01-01T00:00:00Z
    gyro_bias_radps: [0.001, -0.002, 0.0005]
    hard_iron_uT: [10, 5, -3]
    soft_iron: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
    mag_residual_uT: 0.5
    mag_coverage: 0.9
  - key: /dev/i2c-1:mux0x70:ch4:0x68
    name: imu1
    updated_utc: 2026-01-01T00:00:00Z
    accel_bias_mps2: [0.1, 0, 0]
    accel_correction: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
    accel_residual_mps2: 0.01
