"""The simultaneous-arrival task as a batched core and its Gymnasium, PettingZoo and SB3 VecEnv views, and the
budgeted communication, partial-observation and team-reward wrappers for any PettingZoo env."""

from sb3_rmaddpg.envs.arrival import ArrivalCore
from sb3_rmaddpg.envs.arrival_vec import ArrivalVecEnv, make_arrival_vec_env
from sb3_rmaddpg.envs.channel import CommChannel, HideObservation
from sb3_rmaddpg.envs.gym_arrival import ENV_ID, SimultaneousArrivalEnv, register_envs
from sb3_rmaddpg.envs.rewards import TeamReward

__all__ = [
    "ENV_ID",
    "ArrivalCore",
    "ArrivalVecEnv",
    "CommChannel",
    "HideObservation",
    "SimultaneousArrivalEnv",
    "TeamReward",
    "make_arrival_vec_env",
    "register_envs",
]
