# (the previous td3.yaml, on a DummyVecEnv of 4 linear-plant envs) TD3 on MaglevEMS-v0 without disturbance information. TD3 updates every step, so it runs far
# fewer env steps/s than PPO on a CPU; the committed policies are PPO's.
algo: td3
n_timesteps: 200000
n_envs: 4
policy: MlpPolicy
hyperparams:
  learning_rate: 3.0e-4
  buffer_size: 200000
  batch_size: 256
  learning_starts: 5000
  gamma: 0.99
  tau: 0.005
  policy_delay: 2
  train_freq: 8
  gradient_steps: 8
policy_kwargs:
  net_arch: [64, 64]
env_kwargs:
  plant: linear
  load: mixed
  observe_disturbance: false
  observe_integral: true
max_episode_steps: 2000
normalize: {norm_obs: true, norm_reward: false, clip_obs: 10.0}
eval_max_episode_steps: 3000
eval_freq: 20000
n_eval_episodes: 4
checkpoint_freq: 50000
seed: 0
