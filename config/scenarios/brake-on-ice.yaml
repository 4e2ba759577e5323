# Braking on ice (mu 0.15) from 50 km/h with the car's ABS (vehicle.yaml brakes.antilock):
# it cycles each wheel's brake torque, so the wheels keep turning with slip around -0.05 to
# -0.15, and the free rear wheels read that much under the car's speed (the speed estimator
# follows them: README, "The vehicle"); at 2 s the pedal is released. Without ABS every
# wheel locks (tests/core/test_braking.py).
description: 50 km/h on ice (mu 0.15), full brake pedal in 0.2 s at 0.5 s with ABS, released at 2 s
duration_s: 3.5
initial_speed_mps: 13.9
seed: 5
driver:
  pedal: 0.1
  start_s: 0.0
  ramp_s: 0.0
  brake_pedal: 1.0
  brake_start_s: 0.5
  brake_ramp_s: 0.2
  brake_release_s: 2.0
road:
  default_mu: 1.0
  segments:
    - {start_m: -10.0, end_m: 1000.0, mu_left: 0.15, mu_right: 0.15}
