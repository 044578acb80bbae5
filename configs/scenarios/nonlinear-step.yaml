# A sudden load on the nonlinear plant: a 2-6 kN step at 1-2 s (per seed), start 10 +- 0.5 mm.
# The settling-time metric measures the recovery after the step.
description: nonlinear plant, 2-6 kN step at 1-2 s, start 10 +- 0.5 mm
plant: nonlinear
load: step
load_kwargs:
  magnitude_n: [2000.0, 6000.0]
  time_s: [1.0, 2.0]
initial_gap_offset_m: 0.0005
steps: 10000
