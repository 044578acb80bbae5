# A trained Stable-Baselines3 policy: agents.make("sb3", env, path="results/policies/ppo").
# Its information tier follows the policy's observation: "measured" if it observes the load.
description: "a PPO/SAC/TD3 policy trained with maglev-bench train"
entry_point: "maglev_gym.agents.sb3_policy:SB3Policy"
settings: {}
