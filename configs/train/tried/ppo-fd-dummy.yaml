# PPO on MaglevEMS-v0 WITH the measured disturbance force (privileged; compare with MPC-fd).
# Shape follows rl-baselines3-zoo: n_envs, n_timesteps, policy, hyperparams, env_kwargs, normalize.
# The recipe of the committed policy results/policies/ppo-fd (DummyVecEnv of ten variant envs):
# maglev-bench train --algo ppo --config configs/train/tried/ppo-fd-dummy.yaml --out results/policies/ppo-fd
algo: ppo
n_timesteps: 2000000
n_envs: 10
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
  load: mixed               # ramp-and-hold to -0.25..8 kN plus a 0-2.9 kN, 0.2-5 Hz harmonic
  load_kwargs: {ramp_magnitude_n: [-250.0, 8000.0], amplitude_n: [0.0, 2900.0]}
  observe_disturbance: true
  observe_integral: true    # offset-free control under sustained loads
# Domain randomization by env: env j trains on variant j (both plants, and the realism options
# of the robustness suite: voltage drive through the current loop, sensor noise and delay,
# parameter mismatch), pure harmonic loads with upward half-waves, and sustained high loads. The leaderboard's scenarios draw their own episodes.
env_variants:
  - {plant: linear}
  - {plant: linear, load: harmonic, load_kwargs: {amplitude_n: [0.0, 3000.0], frequency_hz: [0.2, 5.0], phase_rad: [0.0, 6.283]}}
  - {plant: linear, load: steady, load_kwargs: {magnitude_n: [5000.0, 9500.0], ramp_time_s: [0.5, 5.0]}}
  - {plant: nonlinear}
  - {plant: nonlinear, load: steady, load_kwargs: {magnitude_n: [5000.0, 12000.0], ramp_time_s: [0.5, 5.0]}}
  - {plant: nonlinear, load: harmonic, load_kwargs: {amplitude_n: [0.0, 3000.0], frequency_hz: [0.2, 5.0], phase_rad: [0.0, 6.283]}}
  - {plant: nonlinear, actuator: voltage_loop, current_loop_bandwidth_hz: 200.0}
  - {plant: nonlinear, actuator: voltage_loop, current_loop_bandwidth_hz: 200.0, sensor: {gap_noise_std_m: 1.0e-5, delay_steps: 1}}
  - {plant: nonlinear, sensor: {gap_noise_std_m: 1.0e-5, gap_quantization_m: 5.0e-6, delay_steps: 1}}
  - {plant: nonlinear, mismatch: {mass_factor: [0.85, 1.15], pole_area_factor: [0.9, 1.1], turns_factor: [0.95, 1.05], load_share: [0.8, 1.2]}}
eval_env_kwargs:            # validation (best-model choice): nonlinear, mixed load, noisy sensor, 10 s
  plant: nonlinear
  load: mixed
  observe_disturbance: true
  observe_integral: true
  sensor: {gap_noise_std_m: 1.0e-5, delay_steps: 1}
max_episode_steps: 5000      # 5 s: long enough for sustained loads and the integral
normalize: {norm_obs: true, norm_reward: false, clip_obs: 10.0}
eval_max_episode_steps: 10000  # the leaderboard's 10 s horizon
eval_freq: 150000
n_eval_episodes: 3
eval_seed: 100000
checkpoint_freq: 100000
seed: 0
torch_threads: 1
