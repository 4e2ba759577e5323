# State estimator (traction_control.estimation.speed): Kalman filter on [V, accelerometer bias]
# with the accelerometer as input and the mean undriven rear-wheel speed as measurement.
accel_noise_std_mps2: 0.3        # process noise: accelerometer noise plus pitch/grade effects, per sample (Q_vv = (this x T_s)^2 each step: white per sample, so its variance per second grows with T_s)
bias_walk_std_mps2_sqrt_s: 0.02  # random walk of the accelerometer bias
speed_meas_std_mps: 0.01         # rear wheel speed x R: sensor noise plus rear tyre slip
# Braking, the free rear wheels are no reference (estimation/wheel_reference.py). Each wheel
# sample is fused 0.1 s late, once the wheels after it are known, and only while trusted.
# They are distrusted when their speed changed from the sample to now by more than 0.05 m/s
# apart from what the accelerometer says (the sensors' noise makes that difference 0.006
# m/s rms; a bias error of 0.4 m/s^2 would use the rest): a wheel locking, slipping more and
# more (a rear tyre braked at 0.5 g slips about 2 %: slip stiffness 21.5 Fz at the rear
# load, vehicle.yaml's 25 % rear share; 0.2 m/s at 36 km/h) or spinning back up;
wheel_window_s: 0.1
wheel_consistency_mps: 0.05
# ... or when slower than the estimate by more than 0.05 m/s (12 sigma of the two rear
# wheels' mean in sensors.yaml, 5 of speed_meas_std_mps), or by 3 sigma of the innovation
# once the estimate has grown that uncertain.
wheel_gate_mps: 0.05
wheel_gate_sigmas: 3.0
# Distrusted wheels that are steady for 0.5 s are taken back even far from the estimate,
# which drifted meanwhile, or whose bias went wrong (a grade coming up), so the filter cannot
# lock itself out; for 0.5 s more they need only be close, and the bias is learnt anew
# (its standard deviation reset to 1 m/s^2). Steady: their acceleration over a window is that of the window before
# (within wheel_consistency_mps, no accelerometer involved), they turn at 0.5 m/s or more,
# and the two differ by 0.5 m/s at most (1.4 m of track at 0.35 rad/s of yaw: cornering
# at 3.5 m/s^2 from 36 km/h). A locked wheel, or one of the two locked, is never steady; a
# wheel braked at a steady slip is (there is no brake signal in the messages to tell).
wheel_settle_s: 0.5
wheel_rolling_mps: 0.5
wheel_spread_mps: 0.5
# Wheels slower than 0.5 m/s are steady only while the accelerometer (less its bias) reads
# under 0.2 m/s^2: the car stands (after a knock on the accelerometer, say). Locked wheels
# sliding on mu 0.05 read 0.5 m/s^2 of deceleration.
wheel_rest_accel_mps2: 0.2
slip_ratio_floor_mps: 0.1        # floor of omega R in the reported slip ratio (9)
