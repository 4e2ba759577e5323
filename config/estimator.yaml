# State estimator (traction_control.estimation.speed): Kalman filter on [V, accelerometer bias]
# with the accelerometer as input and the mean undriven rear-wheel speed as measurement.
accel_noise_std_mps2: 0.3        # process noise: accelerometer noise plus pitch/grade effects, per sample (Q_vv = (this x T_s)^2 each step: white per sample, so its variance per second grows with T_s)
bias_walk_std_mps2_sqrt_s: 0.02  # random walk of the accelerometer bias
speed_meas_std_mps: 0.01         # rear wheel speed x R: sensor noise plus rear tyre slip
slip_ratio_floor_mps: 0.1        # floor of omega R in the reported slip ratio (9)
gnss:                            # GNSS aiding of S (traction_control.estimation.gnss); used when fixes come
  apply_delay_s: 0.1             # a fix acts 0.1 s after its stamp: above the receiver's latency (sensors.yaml: 0.05 s), so in lockstep it has arrived
  default_std_m: 1.5             # along-road std of a fix that carries no covariance (a standard automotive receiver)
  drift_var_m2_per_m: 0.0001     # dead reckoning's error beyond the wheels' scale (whose own variance the filter takes from the scale), a random walk: 0.32 m std after 1 km (chosen: on a flat track the plant has nothing more, and 1e-5 was better still there; a 5 % grade makes the wheels roll 0.125 % farther than S, 0.25 m on 200 m, which this allows for)
  initial_std_m: 0.0             # the scenarios start at S = 0 exactly; a car whose start is unknown sets metres here
  error_correlation_s: 20.0      # the receiver's error wanders over this long (as sensors.yaml's model; for a real one, from a log at rest); 0: white
  gate_sigma: 5.0                # innovations beyond 5 std are outliers (multipath)
  reset_after_refused: 5         # ... unless 5 in a row are: then dead reckoning is wrong (locked wheels) and the filter restarts on the fix
  max_lateral_m: 20.0            # a fix this far beside the road is not on it
  match_window_m: 100.0          # a fix is matched among the road's pieces within 100 m (+ 5 std of S) of the estimate: a hairpin's other leg is farther along the road
  history_s: 2.0                 # dead-reckoned S kept to match fixes up to 2 s late
  default_speed_std_mps: 0.1     # std of a GNSS speed that carries no covariance
  wheel_gate_mps: 0.3            # rear wheels this far from a GNSS speed (or, between GNSS speeds, from the predicted V) are left out until one agrees (ABS slip: 0.7-2 m/s at 50 km/h; free rolling: < 0.05)
  wheel_agreements_to_trust: 3   # ... and taken back once 3 in a row (0.3 s) agree: the ABS lets a wheel spin up between its dumps
  speed_timeout_s: 0.5            # no GNSS speed for 0.5 s (5 missed at 10 Hz): the receiver is gone, and the wheels are trusted again
  wheel_scale_initial_std: 0.001   # the rear wheels read V (1 + kappa): kappa within 0.1 % before GNSS speeds calibrate it (the plant: -0.05 %; a real tyre may be 0.5 % off, which the speeds teach within seconds; 0.5 % here let the first few epochs teach their noise: brake-on-ice V 0.05 m/s low)
  wheel_scale_walk_per_sqrt_s: 0.00001  # kappa wanders slowly (tyre temperature, load): 0.06 % in an hour
  wheel_scale_min_speed_mps: 5.0   # slower GNSS speeds do not calibrate it (their noise is a large share of them)
  wheel_scale_max_accel_mps2: 1.0  # nor do those while the car accelerates or brakes harder (the rear wheels brake too)
