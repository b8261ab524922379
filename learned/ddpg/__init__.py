"""trapbench's (recurrent) DDPG on the continuous POMDP: a batched trainer for many independent agents."""

#: Bump whenever a change alters what training produces for the same config and seed (run keys).
TRAINER_REVISION = 1

from .config import PRESETS, DDPGConfig, preset
from .trainer import BatchedDDPGTrainer, DDPGPolicy, agent_policy, evaluate_greedy, train_ddpg, uav_config

__all__ = ["TRAINER_REVISION", "PRESETS", "DDPGConfig", "preset", "BatchedDDPGTrainer", "DDPGPolicy", "agent_policy",
           "evaluate_greedy", "train_ddpg", "uav_config"]
