"""FRSVG ("fast recurrent stochastic value gradient", the paper's [69]) reconstructed as RSVG(0)
with Fast-RDPG's in-episode updates, on the shared batched actor-critic trainer (docs/frsvg.md)."""

#: Bump whenever a change alters what training produces for the same config and seed (run keys).
TRAINER_REVISION = 1

from .config import PRESETS, FRSVGConfig, preset
from .trainer import BatchedFRSVGTrainer, FRSVGAlgorithm, train_frsvg

__all__ = ["TRAINER_REVISION", "PRESETS", "FRSVGConfig", "preset", "BatchedFRSVGTrainer", "FRSVGAlgorithm",
           "train_frsvg"]
