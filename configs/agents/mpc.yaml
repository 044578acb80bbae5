# The paper's conventional MPC (Section 3): predicts with zero disturbance.
description: "MPC of paper Section 3 (Euler model, P = 20, delta = 0.8), no disturbance in the prediction"
entry_point: "maglev_gym.agents.mpc:MPC"
settings:
  horizon: 20                    # P, Table 2
  correction: 0.8                # delta, Table 2 / Eq. 14
  output_weight: 1.0             # Q = I (Table 2), per mm^2
  control_weight: 0.005          # W per A^2: not in the paper, calibrated (agents/mpc.py)
  gap_band_m: null               # null: the env's band (10 +- 4 mm), Eq. 17
  slack_weight: 10000.0          # rho1 per mm, exact soft gap constraint
  slack_quadratic_weight: 100.0  # rho2 per mm^2
  solver: proxsuite              # fast path; or a qpsolvers name: daqp, quadprog, proxqp
  eps_abs: 1.0e-9
  max_iter: 1000
  unconstrained_shortcut: true   # skip the solver when the closed form is feasible (then exact)
