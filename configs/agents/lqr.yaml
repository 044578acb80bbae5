# Discrete LQR reference (not in the paper): ZOH model of Eq. 9 plus integral action.
description: "discrete LQR (ZOH, Bryson weights) with integral action; no disturbance information"
entry_point: "maglev_gym.agents.lqr:LQR"
settings:
  gap_scale_m: 0.001          # Bryson: 1 mm
  rate_scale_m_s: 0.05        # 5 cm/s
  integral_scale_m_s: 0.0001  # 0.1 mm s
  current_scale_a: 10.0       # 10 A
  integral_action: true
