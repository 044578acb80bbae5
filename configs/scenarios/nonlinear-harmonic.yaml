# A harmonic load on the nonlinear plant. An EMS coil only attracts, so an upward load above the
# magnet's weight (3.2 kN) cannot be held: the oscillation rides on a 2 kN static load. Per seed:
# amplitude 2-4 kN, frequency 0.5-2 Hz, phase 0-2 pi. Starts at the 10 mm equilibrium.
description: nonlinear plant, 2 kN + (2-4 kN) harmonic at 0.5-2 Hz, random phase, start at equilibrium
plant: nonlinear
load: harmonic
load_kwargs:
  mean_n: 2000.0
  amplitude_n: [2000.0, 4000.0]
  frequency_hz: [0.5, 2.0]
  phase_rad: [0.0, 6.283185307179586]
initial_gap_offset_m: 0.0  # the equilibrium, as in the paper (start offsets: nonlinear-recovery)
steps: 10000
