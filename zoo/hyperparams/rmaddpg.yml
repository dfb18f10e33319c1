# R-MADDPG (LstmPolicy: recurrent actors and critics), keyed by env id as in rl-baselines3-zoo.
# n_timesteps and n_envs shape the run; every other key goes to RecurrentMADDPG(...).
sb3_rmaddpg/SimultaneousArrival-v0:
  n_timesteps: 80000
  policy: LstmPolicy
  n_envs: 8
  learning_rate: 0.01
  tau: 0.01
  batch_size: 32
  learning_starts: 1600
  gamma: 0.95
  train_freq: 25
  gradient_steps: 1
  sequence_length: 25
