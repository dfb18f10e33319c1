from sb3_rmaddpg.rmaddpg.matd3 import RecurrentMATD3
from sb3_rmaddpg.rmaddpg.policies import LstmPolicy, MlpPolicy, RMADDPGPolicy
from sb3_rmaddpg.rmaddpg.rmaddpg import MADDPG, RecurrentMADDPG

__all__ = ["MADDPG", "LstmPolicy", "MlpPolicy", "RMADDPGPolicy", "RecurrentMADDPG", "RecurrentMATD3"]
