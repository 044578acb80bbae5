# The steady load on the nonlinear plant (Eq. 1 with Eq. 4, operating at 21.75 A). Per seed:
# the final load in 6-10 kN and the start gap 10 mm +- 0.5 mm.
description: nonlinear plant, 6-10 kN ramp over 5 s, start 10 +- 0.5 mm
plant: nonlinear
load: steady
load_kwargs:
  magnitude_n: [6000.0, 10000.0]
initial_gap_offset_m: 0.0005
steps: 10000
