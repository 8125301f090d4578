"""The incremental Gaussian memory (paper sec:online) with a bounded mode beyond the paper."""

from perception.memory.config import DEFAULT_MEMORY_CONFIG, MemoryConfig, MemoryMode
from perception.memory.memory import GaussianMemory, UpdateStats

__all__ = ["DEFAULT_MEMORY_CONFIG", "GaussianMemory", "MemoryConfig", "MemoryMode", "UpdateStats"]
