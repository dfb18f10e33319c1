# Recurrent MATD3 (RecurrentMATD3: MADDPG's update with TD3's twin critics, target smoothing and delayed
# policy updates; multi-step targets and PopArt as options), keyed by env id as in rl-baselines3-zoo.
# Not tuned: TD3's own settings (two critics, policy_delay 2, noise 0.2 on the target actors' logits) and
# the batch and learning_starts of rmaddpg.yml's default entry, a starting point for a study
# (--sample-td3, --sample-targets, --sample-normalize-returns, --sample-critic-learning-rate).
# n_timesteps and n_envs shape the run; every other key goes to RecurrentMATD3(...).
# mpe2's speaker-listener as shipped: R-MADDPG (one critic, no delay, no smoothing) with 3-step targets, since
# the word acts one step after it is said, at the MPE study's settings (16 envs, batches of 32 episodes, 16
# updates per 100 steps of each env, lr 0.001): in the levers pilot -8.6 after 1,000,000 steps on seed 0, 89% of
# the way from the listener that ignores the word (-15.7) to the scripted team that talks (-7.8), past their
# midpoint at 504,000 steps (benchmarks/results/comm_levers/results.md). One seed so far.
mpe2.simple_speaker_listener_v4:
  n_timesteps: 1000000
  policy: LstmPolicy
  n_envs: 16
  batch_size: 32
  learning_starts: 3200
  gradient_steps: 16
  learning_rate: 0.001
  n_steps: 3
  policy_delay: 1
  target_policy_noise: 0.0
  policy_kwargs:
    n_critics: 1

# mpe2's reference as shipped: R-MADDPG as above with 3-step targets, every agent trained on the team's reward,
# at the field study's settings (rmaddpg.yml's entry: hard target copies every 50 updates). The field study at
# 2,000,000 steps (benchmarks/results/field/results.md, learner rmaddpg-team-nstep3, 4 seeds): -12.3 +- 0.5,
# every seed above the team that ignores the channel (-17.1), 38%-63% of the way to the team that talks
# (-7.9); 2.6 +- 0.7 above the team reward alone (rmaddpg.yml's entry), its curves past the team that
# ignores the channel at 1,310,400-1,612,800 steps (the team reward alone: 1,713,600-1,915,200).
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
  n_steps: 3
  policy_delay: 1
  target_policy_noise: 0.0
  policy_kwargs:
    n_critics: 1

default:
  n_timesteps: 100000
  policy: MlpPolicy
  n_envs: 8
  batch_size: 64
  learning_starts: 3200
