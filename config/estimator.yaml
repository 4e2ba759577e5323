# State estimator (traction_control.estimation.speed): Kalman filter on [V, accelerometer bias]
# with the accelerometer as input and the mean undriven rear-wheel speed as measurement.
accel_noise_std_mps2: 0.3        # process noise: accelerometer noise plus pitch/grade effects, per sample (Q_vv = (this x T_s)^2 each step: white per sample, so its variance per second grows with T_s)
bias_walk_std_mps2_sqrt_s: 0.02  # random walk of the accelerometer bias
speed_meas_std_mps: 0.01         # rear wheel speed x R: sensor noise plus rear tyre slip
slip_ratio_floor_mps: 0.1        # floor of omega R in the reported slip ratio (9)
