# nonlinear-step with a realistic gap sensor (maglev-gym's choices; no TR08 sensor data is public):
# 10 um noise std (0.1 % of the 10 mm gap), 5 um quantization (a 12-bit ADC over the 0-20 mm
# range: 4.9 um) and one control period (1 ms) of delay (sample, compute, actuate). The gap rate
# in the observation is the 300 Hz low-passed difference of the readings (sensors.SensorOptions).
# Per seed: the noise, the step size and time. 5 s episodes from the equilibrium.
description: nonlinear-step read through a gap sensor with 10 um noise, 5 um steps and 1 ms delay
plant: nonlinear
load: step
load_kwargs:
  magnitude_n: [2000.0, 6000.0]
  time_s: [1.0, 2.0]
initial_gap_offset_m: 0.0  # the equilibrium, as in the paper (start offsets: nonlinear-recovery)
sensor:
  gap_noise_std_m: 1.0e-5
  gap_quantization_m: 5.0e-6
  delay_steps: 1
steps: 5000
