board:
  kind: simulated
  sensors:
    - {name: a, position_m: [0, 0, 0], rotation_deg: [90, 0, 0], mux_channel: 2}
    - {name: b, position_m: [0.0254, 0, 0], rotation_deg: [0, 180, 0], mux_channel: 4, address: 0x69}
fusion: {rate_hz: 200, world_frame: ned}
sim:
  seed: 7
  faults:
    - {sensor: 1, kind: disconnect, start_s: 1, end_s: 2}
    - {sensor: 0, kind: bus_errors, start_s: 0, end_s: .inf, magnitude: 0.1}
    - {sensor: -1, kind: mag_disturbance, start_s: 3, end_s: 4, magnitude: 20, direction: [1, 0, 0]}
control: {socket_path: "/tmp/x.sock", max_request_bytes: 4096}
