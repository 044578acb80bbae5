# MPC-fd on a disturbance observer's estimate of the load (no privileged information).
description: "MPC-dob: MPC-fd (paper Section 3) fed by a Kalman-filter load estimate instead of the measured force"
entry_point: "maglev_gym.agents.mpc_dob:MPCDOB"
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
  gap_noise_std_m: 1.0e-5            # sensor noise std the filter assumes
  disturbance_rate_std_n_s: 2000.0   # random-walk intensity of the load estimate
  acceleration_noise_std_m_s2: 0.1   # model-error intensity on the gap acceleration
  use_gap_rate: false
