# The case-study vehicle: a small front-wheel-drive electric car with one central
# motor, a single-speed reduction and an open differential (as the paper's EV,
# Sec. 2). The paper gives only tau = 140 ms; everything else is chosen here for an
# A-segment FWD EV and says where it comes from. SI units; every key ends in its unit.
# This file is the single source of vehicle facts: the plant uses it as it is, and
# the controller's internal model (eq. 1-18) derives its parameters from it
# (traction_control.model.internal.InternalModelParams.from_vehicle).
body:
  mass_kg: 1310                 # VW e-up! (2020) EU mass in running order 1235 kg (which includes a 75 kg driver) + 75 kg: a passenger or luggage
  wheelbase_m: 2.42             # VW e-up! wheelbase
  cog_height_m: 0.55            # assumed: typical for a small hatchback with floor battery
  front_weight_fraction: 0.58   # assumed: FWD hatchback, front motor, floor battery
  drag_area_m2: 0.64            # Cd 0.308 x frontal area 2.07 m^2 (e-up! class)
  air_density_kgpm3: 1.2        # ISA sea level, 20 C
  rolling_resistance: 0.010     # low-rolling-resistance passenger tyre (EU label class B-C)
  pitch_time_constant_s: 0.08   # assumed: lag of load transfer from suspension pitch (~2 Hz)
  gravity_mps2: 9.81
wheels:
  radius_m: 0.29                # rolling radius of a 185/60 R15 tyre (unloaded 0.30 m)
  front_inertia_kgm2: 0.9       # assumed: 15" steel wheel + tyre ~0.7, hub/disc 0.15, half-shaft
  rear_inertia_kgm2: 0.8        # assumed: wheel + tyre + hub/drum
powertrain:
  time_constant_s: 0.14         # the paper, Sec. 4.1 (tip-in / tip-out tests)
  delay_s: 0.0                  # the paper's experiment: no pure delay; Sec. 5.3 sweeps 0-60 ms
  gear_ratio: 8.16              # VW e-up! single-speed reduction (about 8.16:1)
  efficiency: 0.97              # assumed: single-stage helical gear + open differential
  motor_inertia_kgm2: 0.03      # assumed: rotor of a 60 kW PMSM (about 9 kg, 60 mm radius) + shaft
  motor_max_torque_nm: 212      # VW e-up! (2020) motor peak torque
  motor_max_power_w: 61000      # VW e-up! (2020) motor peak power
  motor_max_speed_radps: 1047   # 10000 rpm: assumed end of the torque-speed envelope
brakes:
  # assumed: front discs, rear drums; full pedal asks for 1.1 g on dry tarmac
  # (1.1 x 1310 kg x 9.81 m/s^2 x 0.29 m = 4100 N m at the wheels), split 75/25 front/rear
  front_max_torque_nm: 1540     # per front wheel
  rear_max_torque_nm: 510       # per rear wheel: without ABS it locks on dry tarmac at full pedal
  antilock:
    # assumed: the three-mode valve logic of a hydraulic ABS unit on each wheel's slip ratio
    # (model/antilock.py). The tyre's braking peak is at slip -0.14 to -0.16 on dry tarmac
    # (tire below, 5 to 2 kN), so a wheel is dumped near it; on ice the peak is at -0.02 and
    # the unit cycles beyond it, as ABS does on ice. Rates: a full-pedal torque gone in
    # 33 ms (an outlet valve open) and back in 0.33 s; each wheel is dumped 4-8 times a second.
    enabled: true
    dump_slip: -0.15
    apply_slip: -0.05
    dump_rate_per_s: 30.0
    apply_rate_per_s: 3.0
    hold_s: 0.03                # then the pressure is built again slowly, in steps on a car
    reapply_rate_per_s: 1.0     # a full-pedal torque back in 1 s
    min_speed_mps: 1.5          # about 5 km/h: below it the pedal acts directly
tire:
  # Pure longitudinal Magic Formula (Pacejka 2002 form). Coefficients of the order of
  # the 205/60 R15 example passenger tyre in Pacejka, Tire and Vehicle Dynamics (2012),
  # App. 3, used here as representative of a 185/60 R15; scaling factors are 1 and the
  # road enters as lambda_mu = mu (the paper's mu, eq. 11-12): 1.0 dry tarmac.
  nominal_load_n: 4000
  pCx1: 1.685
  pDx1: 1.21
  pDx2: -0.037
  pEx1: 0.344
  pEx2: 0.095
  pEx3: -0.020
  pEx4: 0.0
  pKx1: 21.51
  pKx2: -0.163
  pKx3: 0.245
  # Transient behaviour: relaxation length sigma_k = K_x(F_z) / carcass stiffness,
  # about 0.16 m at nominal load (the 0.1-0.3 m range in Pacejka (2012) Ch. 7).
  carcass_stiffness_npm: 550000 # assumed: gives sigma_k ~ 0.16 m
  carcass_damping_nspm: 3000    # assumed: damping ratio at rest ~0.43 of the front wheels' common mode, 0.62 of their antisymmetric mode, 0.66 of the rear wheels (k r / (2 sqrt(c J)))
