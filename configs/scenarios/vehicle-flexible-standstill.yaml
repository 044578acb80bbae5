# The vehicle standing at midspan of a flexible 24 m girder (3 modes; first mode 5.0 Hz, the
# Shanghai girder's mass: maglev_gym.dynamics.guideway), with the passenger load step of
# vehicle-load-step: the loop must hold the gap without self-exciting the girder
# (docs/vehicle.md, "Standstill self-excitation"). Per seed: the step, the start offset.
description: K = 2 standing on a flexible 24 m girder (5 Hz), a 2-6 kN body load step
n_magnets: 2
guideway: flexible
span_m: 24.0
n_modes: 3
load: step
load_kwargs:
  magnitude_n: [2000.0, 6000.0]
  time_s: [1.0, 2.0]
steps: 5000
