"""The simultaneous-arrival task as a batched core and its Gymnasium, PettingZoo and SB3 VecEnv views."""

from sb3_rmaddpg.envs.arrival import ArrivalCore
from sb3_rmaddpg.envs.gym_arrival import ENV_ID, SimultaneousArrivalEnv, register_envs
from sb3_rmaddpg.envs.vec_env import ArrivalVecEnv, make_arrival_vec_env

__all__ = [
    "ENV_ID",
    "ArrivalCore",
    "ArrivalVecEnv",
    "SimultaneousArrivalEnv",
    "make_arrival_vec_env",
    "register_envs",
]
