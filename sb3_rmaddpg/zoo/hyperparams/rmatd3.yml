# Recurrent MATD3 (RecurrentMATD3: MADDPG's update with TD3's twin critics, target smoothing and delayed
# policy updates; multi-step targets and PopArt as options), keyed by env id as in rl-baselines3-zoo.
# Not tuned: TD3's own settings (two critics, policy_delay 2, noise 0.2 on the target actors' logits) and
# the batch and learning_starts of rmaddpg.yml's default entry, a starting point for a study
# (--sample-td3, --sample-targets, --sample-normalize-returns, --sample-critic-learning-rate).
# n_timesteps and n_envs shape the run; every other key goes to RecurrentMATD3(...).
default:
  n_timesteps: 100000
  policy: MlpPolicy
  n_envs: 8
  batch_size: 64
  learning_starts: 3200
