# A 60 s drive for timing runs (traction bench's realtime graph): full pedal from rest,
# then wet boards (mu 0.3) for 10 m after every 40 m of dry tarmac, so the controller
# keeps intervening. Not one of the paper's experiments.
description: 60 s, full pedal, wet patch of 10 m every 50 m (timing and endurance)
duration_s: 60.0
initial_speed_mps: 0.0
seed: 5
driver:
  pedal: 1.0
  start_s: 0.0
  ramp_s: 0.0
road:
  default_mu: 1.0
  segments:
    - {start_m: -10.0, end_m: 20.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 20.0, end_m: 30.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 30.0, end_m: 70.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 70.0, end_m: 80.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 80.0, end_m: 120.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 120.0, end_m: 130.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 130.0, end_m: 170.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 170.0, end_m: 180.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 180.0, end_m: 220.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 220.0, end_m: 230.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 230.0, end_m: 270.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 270.0, end_m: 280.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 280.0, end_m: 320.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 320.0, end_m: 330.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 330.0, end_m: 370.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 370.0, end_m: 380.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 380.0, end_m: 420.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 420.0, end_m: 430.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 430.0, end_m: 470.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 470.0, end_m: 480.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 480.0, end_m: 520.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 520.0, end_m: 530.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 530.0, end_m: 570.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 570.0, end_m: 580.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 580.0, end_m: 620.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 620.0, end_m: 630.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 630.0, end_m: 670.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 670.0, end_m: 680.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 680.0, end_m: 720.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 720.0, end_m: 730.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 730.0, end_m: 770.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 770.0, end_m: 780.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 780.0, end_m: 820.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 820.0, end_m: 830.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 830.0, end_m: 870.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 870.0, end_m: 880.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 880.0, end_m: 920.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 920.0, end_m: 930.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 930.0, end_m: 970.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 970.0, end_m: 980.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 980.0, end_m: 1020.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 1020.0, end_m: 1030.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 1030.0, end_m: 1070.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 1070.0, end_m: 1080.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 1080.0, end_m: 1120.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 1120.0, end_m: 1130.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 1130.0, end_m: 1170.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 1170.0, end_m: 1180.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 1180.0, end_m: 1220.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 1220.0, end_m: 1230.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 1230.0, end_m: 1270.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 1270.0, end_m: 1280.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 1280.0, end_m: 1320.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 1320.0, end_m: 1330.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 1330.0, end_m: 1370.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 1370.0, end_m: 1380.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 1380.0, end_m: 1420.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 1420.0, end_m: 1430.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 1430.0, end_m: 1470.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 1470.0, end_m: 1480.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 1480.0, end_m: 1520.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 1520.0, end_m: 1530.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 1530.0, end_m: 1570.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 1570.0, end_m: 1580.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 1580.0, end_m: 1620.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 1620.0, end_m: 1630.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 1630.0, end_m: 1670.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 1670.0, end_m: 1680.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 1680.0, end_m: 1720.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 1720.0, end_m: 1730.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 1730.0, end_m: 1770.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 1770.0, end_m: 1780.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 1780.0, end_m: 1820.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 1820.0, end_m: 1830.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 1830.0, end_m: 1870.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 1870.0, end_m: 1880.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 1880.0, end_m: 1920.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 1920.0, end_m: 1930.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 1930.0, end_m: 1970.0, mu_left: 1.0, mu_right: 1.0}
    - {start_m: 1970.0, end_m: 1980.0, mu_left: 0.3, mu_right: 0.3}
    - {start_m: 1980.0, end_m: 2020.0, mu_left: 1.0, mu_right: 1.0}
