# The paper's PID (Fig. 3): gains on the gap error in metres, output in amperes.
description: "PID of paper Fig. 3 (KP 7000, KI 1000, KD 800), conditional-integration anti-windup"
entry_point: "maglev_gym.agents.pid:PID"
settings:
  kp_a_m: 7000.0      # Fig. 3
  ki_a_m_s: 1000.0    # Fig. 3
  kd_a_s_m: 800.0     # Fig. 3, on the measured gap rate
  anti_windup: conditional
