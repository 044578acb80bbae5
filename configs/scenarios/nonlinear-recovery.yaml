# Recovery from a start offset (beyond the paper): no load; the magnet starts up to 0.5 mm above
# or below the 10 mm equilibrium (uniform in +-0.5 mm, drawn per seed) at the operating current.
# Reported in its own table of leaderboard.md (overshoot past 10 mm, settling time into the
# 0.1 mm band, IAE), not in the main score, whose scenarios start at the equilibrium as the
# paper's do. 3 s: every baseline settles well within it.
description: nonlinear plant, no load, start 10 +- 0.5 mm (recovery)
plant: nonlinear
load: none
initial_gap_offset_m: 0.0005
steps: 3000
