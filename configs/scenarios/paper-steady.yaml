# The paper's steady load (Section 4, Fig. 4): the linear numerical model (Eq. 9) at the Table 1
# operating point, 0 -> 8 kN ramped over 0-5 s then held, starting at the 10 mm equilibrium.
# Deterministic: every seed gives the same episode (confidence intervals of zero width).
description: paper model, 0->8 kN ramp over 5 s, start at equilibrium
plant: linear
load: steady
initial_gap_offset_m: 0.0
steps: 10000
