# Braking without ABS on ice (mu 0.15) from 50 km/h: every wheel locks, the free rear wheels
# read about 0 while the car slides on (the speed estimator follows them: README, "The
# vehicle"), and at 2 s the pedal is released and the tyres spin the wheels up again.
description: 50 km/h on ice (mu 0.15), full brake pedal in 0.2 s at 0.5 s, no ABS, released at 2 s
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
