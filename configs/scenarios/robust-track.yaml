# nonlinear-step over an uneven guideway at 300 km/h: the German vertical track spectrum ("low
# interference"; a rail spectrum, no public maglev guideway spectrum exists; maglev_gym.dynamics.track),
# wavelengths 1-80 m, scaled by 0.25 for a maglev guideway's tighter tolerances (rms 0.53 mm).
# The gap is measured against the guideway. Per seed: the profile, the step.
description: nonlinear-step over a German-spectrum guideway at 300 km/h, amplitude x0.25 (rms 0.53 mm)
plant: nonlinear
load: step
load_kwargs:
  magnitude_n: [2000.0, 6000.0]
  time_s: [1.0, 2.0]
initial_gap_offset_m: 0.0  # the equilibrium, as in the paper (start offsets: nonlinear-recovery)
track:
  spectrum: german-low
  speed_m_s: 83.33333333333333
  amplitude_scale: 0.25
  n_components: 100
steps: 5000
