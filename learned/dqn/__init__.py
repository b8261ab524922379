"""trapbench's DQN / Double DQN: a batched trainer for many independent agents (see trainer.py)."""

#: Bump whenever a change alters what training produces for the same config and seed: stored runs
#: of an older revision are then not reused (the evaluation store keys runs by it).
TRAINER_REVISION = 2

from .config import DQNConfig
from learned.metrics import episodes_to_converge
from .trainer import BatchedDQNTrainer, Progress, TrainResult, agent_seeds, evaluate_greedy, train_agents

__all__ = ["TRAINER_REVISION", "DQNConfig", "BatchedDQNTrainer", "Progress", "TrainResult", "agent_seeds", "evaluate_greedy",
           "episodes_to_converge", "train_agents"]
