"""Mappers: the perception protocol, the oracle mapper and the factory the env uses."""

from gpocc_env.mappers.protocol import Frame, Mapper, labels_from_probs

__all__ = ["Frame", "Mapper", "labels_from_probs"]
