# nonlinear-step on the voltage-driven coil (Eq. 2 with back-EMF; R = 1 ohm, L(z0) = 137 mH,
# chopper limit +-440 V; maglev_gym.dynamics.coil) under an inner PI current loop of 200 Hz bandwidth, so
# the agents still command a current (the action means what it means on the other scenarios).
description: nonlinear-step through the coil's electrical dynamics and a 200 Hz current loop (440 V limit)
plant: nonlinear
load: step
load_kwargs:
  magnitude_n: [2000.0, 6000.0]
  time_s: [1.0, 2.0]
initial_gap_offset_m: 0.0  # the equilibrium, as in the paper (start offsets: nonlinear-recovery)
actuator: voltage_loop
current_loop_bandwidth_hz: 200.0
steps: 5000
