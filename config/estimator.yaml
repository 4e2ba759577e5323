# State estimator (traction_control.estimation.speed): Kalman filter on [V, accelerometer bias]
# with the accelerometer as input and the mean undriven rear-wheel speed as measurement.
accel_noise_std_mps2: 0.3        # process noise: accelerometer noise plus pitch/grade effects, per sample (Q_vv = (this x T_s)^2 each step: white per sample, so its variance per second grows with T_s)
bias_walk_std_mps2_sqrt_s: 0.02  # random walk of the accelerometer bias
speed_meas_std_mps: 0.01         # rear wheel speed x R: sensor noise plus rear tyre slip
# Braking: rear wheels slower than the estimate by more than 0.05 m/s (8 sigma of the wheel
# speed sensor, sensors.yaml, 5 of speed_meas_std_mps) are not fused, since a locked wheel
# reads 0 and a braked one slips (about 2 % at 0.5 g: its slip stiffness 21.5 Fz at the rear
# load, vehicle.yaml's 25 % rear brake share); the filter runs on the accelerometer then.
# Once the estimate's own uncertainty has grown, within 3 sigma of the innovation is fused
# again (the wheels are taken back after a long slide).
wheel_gate_mps: 0.05
wheel_gate_sigmas: 3.0
# ... nor are they when their speed changes faster or slower than the accelerometer says by
# more than 5 m/s^2 (a wheel locking or spinning back up; the sensor's noise gives 1.7 m/s^2
# rms over one 5 ms sample, so 3 sigma: about one sample in 400 is skipped in normal driving)
wheel_accel_gate_mps2: 5.0
slip_ratio_floor_mps: 0.1        # floor of omega R in the reported slip ratio (9)
