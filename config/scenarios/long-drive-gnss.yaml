# Five minutes on a main road with a GNSS receiver (sensors.yaml's: 1.5 m errors that wander
# over 20 s, 10 fixes a second): half pedal from 20 m/s, a wet board (mu 0.3, 10 m) at the
# end of every kilometre. Dead reckoning alone would place the boards further and further
# off over the 10 km; the fixes bound that (README, The vehicle). Not one of the paper's
# experiments.
description: 300 s at half pedal with a GNSS receiver, a wet board every 1000 m
duration_s: 300.0
initial_speed_mps: 20.0
seed: 7
gnss: {}
driver:
  pedal: 0.5
  start_s: 0.0
  ramp_s: 2.0
road:
  default_mu: 1.0
  segments:
    - {start_m: -10.0, end_m: 990.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 990.0, end_m: 1000.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 1000.0, end_m: 1990.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 1990.0, end_m: 2000.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 2000.0, end_m: 2990.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 2990.0, end_m: 3000.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 3000.0, end_m: 3990.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 3990.0, end_m: 4000.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 4000.0, end_m: 4990.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 4990.0, end_m: 5000.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 5000.0, end_m: 5990.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 5990.0, end_m: 6000.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 6000.0, end_m: 6990.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 6990.0, end_m: 7000.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 7000.0, end_m: 7990.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 7990.0, end_m: 8000.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 8000.0, end_m: 8990.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 8990.0, end_m: 9000.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 9000.0, end_m: 9990.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 9990.0, end_m: 10000.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 10000.0, end_m: 10990.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 10990.0, end_m: 11000.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 11000.0, end_m: 11990.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 11990.0, end_m: 12000.0, mu_left: 0.3, mu_right: 0.3}
