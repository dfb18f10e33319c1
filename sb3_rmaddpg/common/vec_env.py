"""The former name of :mod:`sb3_rmaddpg.common.env_adapter`, so that scripts importing it still run; import
from :mod:`sb3_rmaddpg.common.env_adapter` or the package root instead."""

import warnings

from sb3_rmaddpg.common.env_adapter import make_multiagent_vec_env

__all__ = ["make_multiagent_vec_env"]

warnings.warn(
    "sb3_rmaddpg.common.vec_env is renamed sb3_rmaddpg.common.env_adapter: import from there (or from "
    "sb3_rmaddpg)",
    DeprecationWarning,
    stacklevel=2,
)
