# The paper's harmonic load (Section 4, Fig. 5) on the linear numerical model (Eq. 9). The paper
# gives no amplitude or frequency: the env default (see
# maglev_gym.dynamics.loads.HarmonicLoad). Deterministic: every seed gives the same episode.
description: paper model, the env default harmonic load (the paper gives none), start at equilibrium
plant: linear
load: harmonic
initial_gap_offset_m: 0.0
steps: 10000
