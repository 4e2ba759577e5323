# Split friction: the left wheel track turns to wet boards at 1.0 m, the right stays dry.
# The open differential gives both wheels the same torque, so the left one limits traction.
description: dry tarmac, then wet boards (mu 0.3) under the left wheels only, full pedal from rest
duration_s: 2.2
initial_speed_mps: 0.0
seed: 2
driver:
  pedal: 1.0
  start_s: 0.0
  ramp_s: 0.0
road:
  default_mu: 1.0
  segments:
    - {start_m: -10.0, end_m: 1.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 1.0, end_m: 1000.0, mu_left: 0.3, mu_right: 1.0}
