# One point of the disturbance-rejection curve: a 2 kN harmonic load at 10 Hz on the nonlinear
# plant (zero mean and phase, so the load starts at 0; 2 kN stays below the magnet's 3.2 kN
# weight, so the upward half-wave is held with a positive current), start at 10 mm.
# Deterministic: the leaderboard runs it with one seed.
description: nonlinear plant, 2 kN harmonic load at 10 Hz (rejection-curve point)
plant: nonlinear
load: harmonic
load_kwargs:
  amplitude_n: 2000.0
  frequency_hz: 10
  phase_rad: 0.0
  mean_n: 0.0
initial_gap_offset_m: 0.0
steps: 5000
