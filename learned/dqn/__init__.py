"""trapbench's DQN / Double DQN: a batched trainer for many independent agents (see trainer.py)."""
from .config import DQNConfig
from .metrics import episodes_to_converge
from .trainer import BatchedDQNTrainer, Progress, TrainResult, agent_seeds, evaluate_greedy, train_agents

__all__ = ["DQNConfig", "BatchedDQNTrainer", "Progress", "TrainResult", "agent_seeds", "evaluate_greedy",
           "episodes_to_converge", "train_agents"]
