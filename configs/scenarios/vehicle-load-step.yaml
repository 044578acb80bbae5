# A passenger load step on the car body of a two-point frame (K = 2) on the rigid guideway, at
# standstill: 2-6 kN (about 200-600 kg of passengers, maglev-gym's choice) at 1-2 s, per seed.
# From the balanced state, with the frame's heave offset of the env's default (+-0.5 mm) drawn.
description: K = 2 on a rigid guideway, a 2-6 kN load step on the car body at 1-2 s
n_magnets: 2
guideway: rigid
load: step
load_kwargs:
  magnitude_n: [2000.0, 6000.0]
  time_s: [1.0, 2.0]
steps: 5000
