# vehicle-load-step read through a gap sensor per magnet with robust-noise-delay.yaml's
# realism (maglev-gym's choices): 10 um noise std, 5 um quantization, 1 ms delay; the gap rate
# the 300 Hz low-passed difference of the readings. Per seed: the noise, the step.
description: vehicle-load-step through a 10 um noise, 5 um quantization, 1 ms delay gap sensor
n_magnets: 2
guideway: rigid
load: step
load_kwargs:
  magnitude_n: [2000.0, 6000.0]
  time_s: [1.0, 2.0]
sensor:
  gap_noise_std_m: 1.0e-5
  gap_quantization_m: 5.0e-6
  delay_steps: 1
steps: 5000
