# vehicle-load-step with a plant off its nominal data (a controller tuned on the defaults meets
# it): the bracket at the source's upper 450 kg (frame 1050 kg instead of 930 kg; Wang et al.,
# J. Vibration Engineering 39(5), 2026: bracket 330-450 kg) and an air spring 30 % stiffer
# (maglev-gym's choice). Fixed, not drawn per seed: the env draws no vehicle parameters.
description: vehicle-load-step with a 1050 kg frame and a 30 % stiffer air spring
n_magnets: 2
guideway: rigid
vehicle:
  frame_mass_kg: 1050.0
  air_spring_stiffness_n_m: 125097.0
load: step
load_kwargs:
  magnitude_n: [2000.0, 6000.0]
  time_s: [1.0, 2.0]
steps: 5000
