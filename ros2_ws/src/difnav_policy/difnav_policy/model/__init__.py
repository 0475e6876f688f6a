"""The DifNav model: config, frozen encoders, state encoder, diffusion / regression and distance heads."""

from .config import DifNavConfig
from .policy import ActOutput, DifNavPolicy

__all__ = ["ActOutput", "DifNavConfig", "DifNavPolicy"]
