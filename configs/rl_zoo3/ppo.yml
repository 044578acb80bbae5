# Hyperparameters for rl-baselines3-zoo's own trainer (the same settings as configs/train/ppo.yaml):
#   python -m rl_zoo3.train --algo ppo --env MaglevEMS-v0 --gym-packages maglev_gym -conf configs/rl_zoo3/ppo.yml
MaglevEMS-v0:
  n_envs: 8
  n_timesteps: !!float 1e6
  policy: 'MlpPolicy'
  n_steps: 512
  batch_size: 256
  learning_rate: !!float 3e-4
  gamma: 0.99
  gae_lambda: 0.95
  n_epochs: 10
  ent_coef: 0.0
  clip_range: 0.2
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  policy_kwargs: "dict(net_arch=[64, 64], log_std_init=-2.0, activation_fn=nn.Tanh)"
  env_kwargs:
    plant: linear
    load: mixed
    observe_integral: true
    max_episode_steps: 2000
