# As vehicle-irregularity-300 at 430 km/h (119.4 m/s, the Shanghai line's top speed).
description: K = 2 at 430 km/h over a German-spectrum guideway, amplitude x0.25
n_magnets: 2
guideway: rigid
speed_m_s: 119.44444444444444
track:
  spectrum: german-low
  amplitude_scale: 0.25
  n_components: 100
load: none
steps: 5000
