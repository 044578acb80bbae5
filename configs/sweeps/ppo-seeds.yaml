# The batched PPO recipe (configs/train/ppo.yaml) trained with seeds 0-4: the spread of the
# validation score across training seeds that a paper reports (maglev-bench sweep --config
# configs/sweeps/ppo-seeds.yaml). No early stopping: every seed trains to the end, so the
# spread is not cut by the scheduler. Each run stops at the recipe's 270 CPU-s budget (max_cpu_s).
description: batched PPO (configs/train/ppo.yaml) over training seeds 0-4, every seed to the end
train: ppo                  # configs/train/ppo.yaml
set: {}                     # fixed overrides of training-config keys (dotted for nested ones)
space:
  seed: {grid: [0, 1, 2, 3, 4]}
num_samples: 1              # each grid point once
scheduler: {type: fifo}
max_concurrent: 0           # 0: as many trials at once as the Ray cluster has CPUs for
cpus_per_trial: 1
