# R-MADDPG (LstmPolicy: recurrent actors and critics), keyed by env id as in rl-baselines3-zoo.
# n_timesteps and n_envs shape the run; every other key goes to RecurrentMADDPG(...).
sb3_rmaddpg/SimultaneousArrival-v0:
  n_timesteps: 200000
  policy: LstmPolicy
  n_envs: 8
  learning_rate: 0.01
  tau: 0.01
  batch_size: 256
  learning_starts: 25600
  gamma: 0.95
  train_freq: 100
  gradient_steps: 1
