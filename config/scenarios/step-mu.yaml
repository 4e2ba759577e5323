# The paper's experiment (Sec. 4, Fig. 1 and 3): maximum torque from standstill on dry
# tarmac, then a step to wet, soapy plastic boards under both front wheels. The step
# is placed where this vehicle has reached about 10 km/h without intervention
# (passive: 10.1 km/h at 1.0 m). More than 1 s is driven on low friction.
description: dry tarmac (mu 1.0) to wet soapy boards (mu 0.3) at 1.0 m, full pedal from rest
duration_s: 2.2
initial_speed_mps: 0.0
seed: 1
driver:
  pedal: 1.0
  start_s: 0.0
  ramp_s: 0.0
road:
  default_mu: 1.0
  segments:
    - {start_m: -10.0, end_m: 1.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 1.0, end_m: 1000.0, mu_left: 0.3, mu_right: 0.3}
