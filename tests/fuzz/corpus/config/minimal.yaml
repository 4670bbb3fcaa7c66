board:
  sensors:
    - name: imu0
      position_m: [0, 0, 0]
      rotation_deg: [0, 0, 0]
fusion:
  rate_hz: 100
  world_frame: enu
