# A tiny PPO sweep for the tests and a quick look (a few seconds of training per trial): 2 seeds
# x 2 learning rates on short episodes, with ASHA on the validation score.
description: tiny PPO sweep (tests), 2 seeds x 2 learning rates, ASHA
train: ppo
set:
  n_timesteps: 512
  n_envs: 2
  env_variants: []
  max_episode_steps: 200
  eval_max_episode_steps: 200
  eval_freq: 128
  n_eval_episodes: 1
  checkpoint_freq: 128
  hyperparams.n_steps: 64
  hyperparams.batch_size: 64
  hyperparams.n_epochs: 1
space:
  seed: {grid: [0, 1]}
  hyperparams.learning_rate: {grid: [3.0e-4, 1.0e-3]}
num_samples: 1
scheduler: {type: asha, grace_period_steps: 256, reduction_factor: 2}
max_concurrent: 2
cpus_per_trial: 1
