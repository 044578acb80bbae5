# PPO on MaglevEMS-v0 WITH the measured disturbance force (privileged; compare with MPC-fd).
# Shape follows rl-baselines3-zoo: n_envs, n_timesteps, policy, hyperparams, env_kwargs, normalize.
# Reproduce the committed policy: maglev-bench train --algo ppo --config configs/train/ppo-fd.yaml --out results/policies/ppo-fd
algo: ppo
n_timesteps: 1000000
n_envs: 8
policy: MlpPolicy
hyperparams:
  n_steps: 512
  batch_size: 256
  learning_rate: 3.0e-4
  gamma: 0.99
  gae_lambda: 0.95
  n_epochs: 10
  ent_coef: 0.0
  clip_range: 0.2
policy_kwargs:
  net_arch: [64, 64]
  log_std_init: -2.0
  activation_fn: tanh
env_kwargs:
  plant: nonlinear         # the physical magnet (Eq. 1, 4); the policy also runs the linear paper model
  load: mixed               # ramp-and-hold 0-8 kN plus a 0-2.5 kN, 0.2-5 Hz harmonic, per episode
  observe_disturbance: true
  observe_integral: true    # offset-free control under sustained loads
max_episode_steps: 2000
normalize: {norm_obs: true, norm_reward: false, clip_obs: 10.0}
eval_max_episode_steps: 3000
eval_freq: 50000
n_eval_episodes: 4
eval_seed: 100000
checkpoint_freq: 100000
seed: 0
torch_threads: 1
