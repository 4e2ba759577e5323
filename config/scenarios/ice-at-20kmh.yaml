# Rolling start at 20 km/h on dry tarmac, ice (mu 0.15) from 3 m, pedal ramped in 0.1 s.
description: rolling start at 20 km/h, ice (mu 0.15) from 3 m, pedal ramp 0.1 s
duration_s: 2.0
initial_speed_mps: 5.56
seed: 4
driver:
  pedal: 1.0
  start_s: 0.0
  ramp_s: 0.1
road:
  default_mu: 1.0
  segments:
    - {start_m: -10.0, end_m: 3.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 3.0, end_m: 1000.0, mu_left: 0.15, mu_right: 0.15}
