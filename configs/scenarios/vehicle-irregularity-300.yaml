# The guideway irregularity at 300 km/h (83.3 m/s, the Shanghai line's operating speed): the
# German vertical track spectrum (a rail spectrum; maglev_gym.dynamics.track) scaled by 0.25,
# as robust-track.yaml, met by the rear magnet a spacing / v after the front one. Rigid
# guideway, no load. Per seed: the profile.
description: K = 2 at 300 km/h over a German-spectrum guideway, amplitude x0.25
n_magnets: 2
guideway: rigid
speed_m_s: 83.33333333333333
track:
  spectrum: german-low
  amplitude_scale: 0.25
  n_components: 100
load: none
steps: 5000
