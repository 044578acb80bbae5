# The leaderboard suite of `maglev-bench leaderboard` (validated by maglev_gym.benchmark.leaderboard.Suite).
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
agents: [baselines, results/policies/ppo, results/policies/ppo-fd]  # + the committed PPO policies (issue 6)
# Ranking rule: an episode scores its peak |gap - 10 mm| in mm, a failed episode (touch-down or
# loss of levitation) scores failure_value (at least 10 mm, the clearance to the loss-of-
# levitation limit, so that no failure scores better than a real episode); per seed the scores
# are averaged over the scenarios; the agent's score is the mean over seeds (95 % Student-t CI).
# Lower ranks first; ties go to the lower RMS gap error.
score:
  metric: peak_gap_deviation_mm
  failure_value: 10.0
  tie_break: rms_gap_error_mm
# Robustness (beyond the paper): ranked by the same rule in a separate table of leaderboard.md, so
# the main score above stays comparable with the paper's setting. Each is nonlinear-step under one
# realism option (5 s episodes): sensor noise and delay, plant/model mismatch drawn per seed, the
# voltage-driven coil under a 200 Hz current loop, and track irregularity at 300 km/h.
robustness:
  - robust-noise-delay
  - robust-mismatch
  - robust-voltage
  - robust-track
# The disturbance-rejection curve: peak gap deviation against the frequency of a 2 kN harmonic
# load (rejection_curve.png / .json); deterministic scenarios, so one seed.
rejection_curve:
  scenarios:
    - sweep-harmonic-0.5hz
    - sweep-harmonic-1hz
    - sweep-harmonic-2hz
    - sweep-harmonic-5hz
    - sweep-harmonic-10hz
    - sweep-harmonic-20hz
  seeds: [0]
