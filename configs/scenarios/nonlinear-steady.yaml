# The steady load on the nonlinear plant (Eq. 1 with Eq. 4, operating at 21.75 A). Per seed:
# the final load in 6-10 kN. Starts at the 10 mm equilibrium, as the paper's scenarios do.
description: nonlinear plant, 6-10 kN ramp over 5 s, start at equilibrium
plant: nonlinear
load: steady
load_kwargs:
  magnitude_n: [6000.0, 10000.0]
initial_gap_offset_m: 0.0  # the equilibrium, as in the paper (start offsets: nonlinear-recovery)
steps: 10000
