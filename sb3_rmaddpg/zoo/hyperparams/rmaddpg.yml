# R-MADDPG (LstmPolicy: recurrent actors and critics), keyed by env id as in rl-baselines3-zoo.
# n_timesteps and n_envs shape the run; every other key goes to RecurrentMADDPG(...).
#
# SimultaneousArrival-v0: learning_rate, tau and batch_size are trial 15 of the study
# zoo/reports/arrival-po20 (observability:partial comm_budget:20, the env's defaults; 16 trials of
# 64000 steps on 2 shared CPU cores, one seed per trial: a small, noisy search). The other values were
# fixed by hand for that budget, not tuned: 25-step sequences and an update every 25 steps of each env,
# since an update on whole 100-step episodes costs ~4x the CPU and 4x fewer updates fit in the budget.
# Measured over 5 seeds at 64000 steps (zoo/reports/arrival-po20/README.md): far better than the
# paper's defaults (team_dist 1.09 vs 3.82), but the paper's lr/tau/batch 256 on this same entry end
# lower (0.83) at 2.2x the CPU time: these tuned values are the cheap choice, found in a space that
# left out batches above 64.
sb3_rmaddpg/SimultaneousArrival-v0:
  n_timesteps: 64000
  policy: LstmPolicy
  n_envs: 8
  learning_rate: 0.006604692592061718
  tau: 0.027749777720466107
  batch_size: 32
  learning_starts: 1600
  gamma: 0.95
  train_freq: 25
  gradient_steps: 1
  sequence_length: 25

# mpe2's speaker-listener as shipped (25 steps, discrete): the MPE study's settings (16 envs, batches of 32
# episodes, lr 0.001) at EPyMARL's update rate, 0.04 updates per env step (64 per rollout of 100 steps of
# each env), with hard target copies every 200 updates (5,000 env steps, EPyMARL's 200 episodes). The field
# study at 2,000,000 steps (benchmarks/results/field/results.md, learner rmaddpg-utd4, 4 seeds): -8.0 +- 0.1,
# 95%-98% of the way from the listener that ignores the word to the scripted team that talks, past their
# midpoint at 201,600-302,400 steps (EPyMARL's MADDPG: 500,000); about an hour on one core, 2.5x the
# 0.01-rate settings of the spread entry below, which talk too but later (604,800-907,200 steps).
mpe2.simple_speaker_listener_v4:
  n_timesteps: 2000000
  policy: LstmPolicy
  n_envs: 16
  batch_size: 32
  learning_starts: 3200
  gradient_steps: 64
  learning_rate: 0.001
  tau: 1.0
  target_update_interval: 200

# mpe2's spread as shipped (3 agents, 25 steps, discrete): the MPE study's settings with hard target copies
# every 50 updates (16 updates per rollout, 0.01 per env step). The field study at 2,000,000 steps
# (benchmarks/results/field/results.md, learner rmaddpg, 4 seeds): -11.7 +- 0.2, every seed above the scripted
# team whose agents each head for their nearest landmark (-16.1), about half-way to the team on distinct
# landmarks (-7.8), still rising.
mpe2.simple_spread_v4:
  n_timesteps: 2000000
  policy: LstmPolicy
  n_envs: 16
  batch_size: 32
  learning_starts: 3200
  gradient_steps: 16
  learning_rate: 0.001
  tau: 1.0
  target_update_interval: 50

# mpe2's reference as shipped: the same settings, every agent trained on the team's reward (the mean of the
# agents' rewards, EPyMARL's common reward up to scale). On its own reward (mpe2's local_ratio 0.5) an agent's
# own moves weigh a quarter of it, and R-MADDPG ended below the team that ignores the channel (-18.3 against
# -17.1, seed 0); on the team's reward -14.8 +- 0.5 over 4 seeds, every one above it, the channel emerging
# after 1,700,000 steps (benchmarks/results/field/results.md, learner rmaddpg-team). rmatd3.yml's entry adds
# 3-step targets: -12.3 +- 0.5, the channel emerging sooner.
mpe2.simple_reference_v3:
  n_timesteps: 2000000
  policy: LstmPolicy
  n_envs: 16
  env_wrapper: sb3_rmaddpg.envs.rewards.TeamReward
  batch_size: 32
  learning_starts: 3200
  gradient_steps: 16
  learning_rate: 0.001
  tau: 1.0
  target_update_interval: 50

# Any other env (a Gymnasium id, a PettingZoo module such as mpe2.simple_spread_v4, module:callable):
# not tuned, a starting point for a study. RecurrentMADDPG's own defaults are the paper's (Section 5.1:
# learning rate 0.01, tau 0.01, batches of 256 whole episodes, 25600 steps before learning, an update
# every 100 steps of each env); the batch and learning_starts here are smaller, so that a trial of
# 100000 steps on short episodes makes updates early. Tune them (and add an entry for the env).
default:
  n_timesteps: 100000
  policy: LstmPolicy
  n_envs: 8
  batch_size: 64
  learning_starts: 3200
