# LQR reference with load feed-forward (not in the paper): ZOH model of Eq. 9, integral action.
description: "discrete LQR (ZOH, Bryson weights) with integral action and the static load feed-forward f_d / Ki (privileged)"
entry_point: "maglev_gym.agents.lqr:LQRFd"
settings:
  gap_scale_m: 0.001          # Bryson: 1 mm
  rate_scale_m_s: 0.05        # 5 cm/s
  integral_scale_m_s: 0.0001  # 0.1 mm s
  current_scale_a: 10.0       # 10 A
  integral_action: true
