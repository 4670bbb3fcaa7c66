# The IMU of the BROAD dataset (shared/data/broad: Laidig et al. 2021, one myon aktos-t at
# 285.714 Hz), as imu-fusiond's config: what accuracy_benchmark replays every BROAD trial with
# (each trial's own config.yaml gives only the sensors' placement), and what
#   imuctl replay --config config/broad.yaml --input TRIAL/input.csv.gz --output OUT.csv
# runs. Every key not written here has its default (config/README.md).
#
# Noise: measured on the first 3 s of the trials (the board rests there): per-sample 1 sigma
# per axis gyro 1.65e-3 rad/s, accelerometer 0.054 m/s^2, field 0.69 uT (trials 02, 05 and
# 28 agree within 3 %). The densities below give those figures through the filter's noise
# bandwidth (the 92 Hz DLPF setting: gyro 92 Hz, accelerometer 99 Hz; both under the 143 Hz
# Nyquist frequency of the rate): gyro 0.0946 deg/s / sqrt(92 Hz), accel 5.51e-3 g / sqrt(99 Hz).

board:
  sensors:
    - name: imu0
      position_m: [0, 0, 0]
      rotation_deg: [0, 0, 0]
      # The aktos-t is not an MPU-9250: its DLPF setting stands for the noise bandwidth above;
      # its delays are written below.
      dlpf_hz: 92
  timing:
    # Measured: the gyro lags the optical truth's rate by 3.5-4.0 ms (cross-correlation over
    # trials 02, 07 and 21). The accelerometer is taken to share the gyro's sampling chain.
    gyro_delay_s: 0.0035
    accel_delay_s: 0.0035
    # The field's age against the gyro: 10-12 ms on the same trials.
    mag_age_s: 0.01

fusion:
  rate_hz: 285.714286
  world_frame: enu
  gyro_noise_density_dps_rthz: 0.00986
  accel_noise_density_ug_rthz: 553
  mag_noise_uT: 0.69
  # The field's age is measured (10-12 ms above), not implied: known to about 1 ms.
  mag_age_sigma_s: 0.001
  # The accelerometer shares the gyro's sampling chain: no delay error between them (the
  # held-out fit, accuracy_benchmark --fit fusion.accel_delay_sigma_s=0,0.001,0.003,0.005
  # --folds 5, chose 0 in every fold).
  accel_delay_sigma_s: 0
  # Between its measurements the recording repeats the last field: not new measurements.
  mag_skip_repeated: true
  # What the dataset's calibration and its optical truth's alignment leave unobservable, for
  # the published covariance only (no estimate changes): chosen on held-out folds of the trials
  # (accuracy_benchmark --fit ... --fit-score sigma, docs/results.md) as the point whose error /
  # reported sigma is nearest 1 about every axis.
  accel_bias_residual_mps2: 0.05
  mag_heading_residual_deg: 0.5
  # The IMU's gyroscope is calibrated in scale and axes: what is left, on the same folds.
  gyro_scale_residual: 0.001
  magnetic_rejection:
    # The fit for an offset fixed to the board (the magnets attached in trials 32-36) with a
    # memory of 3 s: the held-out fit, accuracy_benchmark --fit
    # fusion.magnetic_rejection.offset_window_s=0,3,5,10,20 --folds 5, chose 3 in every fold.
    offset_window_s: 3
