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
# Distrusted wheels that stay consistent for 1 s while turning at 0.5 m/s or more are taken
# back even far from the estimate (which drifted meanwhile): the filter cannot lock itself
# out. A locked wheel turns at a few cm/s and is never taken back this way; a wheel braked
# at a steady slip is (there is no brake signal in the messages to tell).
wheel_settle_s: 1.0
wheel_rolling_mps: 0.5
slip_ratio_floor_mps: 0.1        # floor of omega R in the reported slip ratio (9)
