# A sudden load on the nonlinear plant: a 2-6 kN step at 1-2 s (per seed), from the 10 mm
# equilibrium.
# The settling-time metric measures the recovery after the step.
description: nonlinear plant, 2-6 kN step at 1-2 s, start at equilibrium
plant: nonlinear
load: step
load_kwargs:
  magnitude_n: [2000.0, 6000.0]
  time_s: [1.0, 2.0]
initial_gap_offset_m: 0.0  # the equilibrium, as in the paper (start offsets: nonlinear-recovery)
steps: 10000
