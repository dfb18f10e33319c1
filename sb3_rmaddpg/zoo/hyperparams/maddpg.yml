# MADDPG (MlpPolicy: feed-forward actors and critics), keyed by env id as in rl-baselines3-zoo.
# Not tuned: the paper's defaults (Wang, Everett, How 2019, Section 5.1), kept as the baseline.
# n_timesteps and n_envs shape the run; every other key goes to MADDPG(...).
sb3_rmaddpg/SimultaneousArrival-v0:
  n_timesteps: 200000
  policy: MlpPolicy
  n_envs: 8
  learning_rate: 0.01
  tau: 0.01
  batch_size: 256
  learning_starts: 25600
  gamma: 0.95
  train_freq: 100
  gradient_steps: 1

# Any other env: not tuned, a starting point (MADDPG's defaults otherwise, the paper's); see rmaddpg.yml.
default:
  n_timesteps: 100000
  policy: MlpPolicy
  n_envs: 8
  batch_size: 64
  learning_starts: 3200
