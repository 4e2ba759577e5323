# NMPC traction controller settings (the paper's Sec. 3 and Table 1).
# Weights are in the paper's raw form of eq. (23) with SI units:
#   l = W_eps (eps_FL^2 + eps_FR^2) + W_T (T_driver - T_mod)^2 + W_int (e_FL^2 + e_FR^2)
# with eps [-], T [N m], e_int [s]. Where each value comes from: see README, "Tuning".
preset: simulation
presets:                        # Table 1 of the paper
  experiment: {horizon_steps: 10, step_s: 0.025, integration_step_s: 0.001}
  simulation: {horizon_steps: 50, step_s: 0.005, integration_step_s: 0.001}
integrator: ros2                # ros2 (L-stable Rosenbrock, default) or rk4
model:
  slip_regularisation_speed_mps: 0.3   # v_reg in the tyre force's slip ratio (9)
  control_floor_speed_mps: 1.0         # v_ctrl: below ~1 m/s the error (17) limits slip speed
reference_slip:                 # eq. (18): sigma_ref = fraction x peak slip ratio of the tyre
  fraction_of_peak: 0.85
  min_mu: 0.05                  # mu below this is treated as this (B0 / mu in eq. 11)
weights:
  slack: 1.0e4
  torque: 1.0e-4
  integral: 1.0e2
integral:
  limit_s: 0.05                 # anti-windup clamp of the carried e_int [s]
solver:
  kind: fast                    # fast (compiled RTI, default), rti (same on HPIPM through CasADi), ipopt (reference)
  qp_solver: condensed          # fast: condensed (projected Newton on the torque QP, default) or hpipm; see README
  preparation: shift            # fast: shift (classic split: at the shifted plan, right after the command, default) or rollout (linearise at the warm start simulated from x_in, once it is known); see README, Solvers
  background_preparation: true  # fast, shift: that preparation runs in a native worker thread while the command goes out
  stage_lanes: fast             # fast: the stages linearised four per call on AVX2 lanes, fast (shared reciprocals, libmvec's sin/cos/atan: equal to rounding, default) or exact (to the bit), or off (one at a time); see README, Solvers
  qp_iter_max: 50               # fast: QP iterations at most (Newton steps, or HPIPM interior-point iterations)
  qp_tol: 1.0e-6                # fast: QP tolerance (condensed: relative projected gradient; HPIPM: residuals)
  qp_block_stages: 2            # fast, hpipm: OCP stages condensed into one QP stage by HPIPM (1: none); 2 measured fastest, see README
  rti_iterations: 1             # rti: Gauss-Newton SQP iterations per control step
  rti_torque_damping_s: 0.25     # proximal weight on the torque step x T_s [s] (50 at 5 ms)
  split_max_state_deviation: 0.3  # fast, shift: prepared QP used while |x_in - predicted x_0| <= this x nominal (motor peak torque, 50 rad/s, 1 m/s, 0.01 s); see README
  hpipm_mode: robust            # HPIPM preset: speed_abs, speed, balance, robust
  max_iter: 200                 # ipopt iterations
  tol: 1.0e-8                   # ipopt KKT tolerance
