# Crossing span joints at 300 km/h: 24 m flexible spans laid end to end (3 modes each), 18 of
# them so that the 5 s run (417 m) never comes back to a span it has left (432 m of loop). Each
# joint changes the span under a magnet, and the girder it leaves keeps vibrating. No
# irregularity, no load: the spans' deflection is the disturbance.
description: K = 2 at 300 km/h across 24 m flexible spans (3 modes each)
n_magnets: 2
guideway: flexible
span_m: 24.0
n_modes: 3
n_spans: 18
speed_m_s: 83.33333333333333
load: none
steps: 5000
