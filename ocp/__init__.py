"""What the problem is: the OCP DSL, models, ready-made problems and exact special cases."""

from . import models
from .problem import OCP, CompiledOCP, FreeTime, bounded
from .signals import Signal, sampled

__all__ = ["OCP", "CompiledOCP", "FreeTime", "Signal", "bounded", "models", "sampled"]
