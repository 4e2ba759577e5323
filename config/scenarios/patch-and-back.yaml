# A wet patch of 2 m starting at 1.0 m, then dry tarmac again: tests the rise back to high mu.
description: dry, a 2 m wet patch (mu 0.3) from 1.0 m, dry again, full pedal from rest
duration_s: 2.4
initial_speed_mps: 0.0
seed: 3
driver:
  pedal: 1.0
  start_s: 0.0
  ramp_s: 0.0
road:
  default_mu: 1.0
  segments:
    - {start_m: -10.0, end_m: 1.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 1.0, end_m: 3.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 3.0, end_m: 1000.0, mu_left: 1.0, mu_right: 1.0}
