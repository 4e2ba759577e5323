# Sensor models of the plant simulator (noise is Gaussian, seeded per scenario).
wheel_speed:
  noise_std_radps: 0.02      # ABS wheel-speed sensor with period measurement at 200 Hz (~0.006 m/s)
  resolution_radps: 0.001    # quantisation of the reported speed
accelerometer:
  noise_std_mps2: 0.05       # automotive MEMS IMU, longitudinal axis, in the 200 Hz band
  bias_mps2: 0.03            # constant bias (mounting + offset), estimated by the state estimator
motor_torque:
  noise_std_nm: 0.5          # inverter's torque estimate from phase currents
gnss:                        # GNSS receiver, on in a scenario with `gnss:` (values chosen, not from a datasheet)
  rate_hz: 10.0              # fixes per second, usual for automotive receivers
  horizontal_std_m: 1.5      # east and north error of a single-frequency receiver; an RTK receiver: ~0.02
  error_correlation_s: 20.0  # the error wanders (atmosphere, multipath): it does not average out within a fix or two
  latency_s: 0.05            # from a fix's validity to its report
  speed_std_mps: 0.05        # east and north Doppler velocity error, white
  tunnel_start_m: 0.0        # a tunnel from here along the road: each epoch no fix, no velocity ...
  tunnel_length_m: 0.0       # ... for this long [m]; 0: none (a scenario sets both, e.g. gnss: {tunnel_start_m: 3000, tunnel_length_m: 2000})
