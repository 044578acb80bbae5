# The leaderboard suite of `maglev-bench leaderboard` (validated by maglev_gym.leaderboard.Suite).
# Every agent runs every scenario with every seed (the same seeds for all agents).
description: the paper's two loads on the paper model, and steady, harmonic and step loads on the nonlinear plant
scenarios:
  - paper-steady        # deterministic: all seeds give the same episode (zero-width CI)
  - paper-harmonic      # deterministic, as above
  - nonlinear-steady    # per seed: final load 6-10 kN, start gap 10 +- 0.5 mm
  - nonlinear-harmonic  # per seed: amplitude, frequency, phase, start gap
  - nonlinear-step      # per seed: step size and time, start gap
seeds: [0, 1, 2, 3, 4]
# "baselines" stands for every agent registered in agents/ (except the SB3 model loader);
# add entry points (module:Class) or SB3 model paths here or with --agent.
agents: [baselines]
# Ranking rule: an episode scores its peak |gap - 10 mm| in mm, a failed episode (touch-down or
# loss of levitation) scores failure_value; per seed the scores are averaged over the scenarios;
# the agent's score is the mean over seeds (95 % Student-t CI). Lower ranks first; ties go to
# the lower RMS gap error.
score:
  metric: peak_gap_deviation_mm
  failure_value: 10.0
  tie_break: rms_gap_error_mm
