# nonlinear-step on a magnet that differs from the nominal model the agents are built on (paper
# Table 1), drawn per seed (maglev_gym.dynamics.mismatch): mass +-15 % (what the magnet carries of its
# bogie and attachments), pole area +-10 % (Table 1 itself is off by 15 % in N^2 A: F(i0, z0) =
# 2737 N against m g = 3237 N), effective turns +-5 %, and the share of the primary-suspension
# load this magnet carries +-20 % (the measured f_d seen by MPC-fd and LQR-fd stays nominal).
description: nonlinear-step with mass +-15 %, pole area +-10 %, turns +-5 %, load share +-20 % drawn per seed
plant: nonlinear
load: step
load_kwargs:
  magnitude_n: [2000.0, 6000.0]
  time_s: [1.0, 2.0]
initial_gap_offset_m: 0.0  # the equilibrium, as in the paper (start offsets: nonlinear-recovery)
mismatch:
  mass_factor: [0.85, 1.15]
  pole_area_factor: [0.9, 1.1]
  turns_factor: [0.95, 1.05]
  load_share: [0.8, 1.2]
steps: 5000
