"""``mapper="gpocc"`` of ``GPOcc/Drive-v0``: the learned surround mapper, built from a drive checkpoint.

The perception package (and torch) is imported only here, inside :func:`make_surround_gpocc`, when
an env asks for the mapper; ``import gpocc_env`` loads neither. The checkpoint itself is read at the
mapper's first use (:class:`perception.drive.mapper.LazySurroundGPOccMapper`).
"""

from __future__ import annotations

from typing import Any

from gpocc_env.mappers.protocol import Mapper

DRIVE_CHECKPOINT_NAME = "gpocc_pp_drive.pt"  # the shipped GPOcc++ of the streets (assets/checkpoints/)


def make_surround_gpocc(checkpoint: str | None = None, **kwargs: Any) -> Mapper:
    """The lazily built GPOcc++ surround mapper.

    Args:
        checkpoint: A drive checkpoint (default: the shipped ``assets/checkpoints/gpocc_pp_drive.pt``).
        **kwargs: ``device`` and :class:`perception.drive.mapper.SurroundGPOccConfig` fields; the
            checkpoint's ``surround_mapper_defaults`` fill the others.

    Raises:
        ImportError: The perception package (or torch) cannot be imported.
        FileNotFoundError: The checkpoint does not exist.
        ValueError: Unknown or invalid keyword arguments.
    """
    if checkpoint is None:
        from assets import asset_path

        checkpoint = str(asset_path("checkpoints", DRIVE_CHECKPOINT_NAME))
    try:
        from perception.drive.mapper import LazySurroundGPOccMapper
    except ImportError as err:  # the perception package is optional for env users
        raise ImportError(
            f"mapper='gpocc' (Drive-v0) needs perception.drive.mapper (the perception package and torch): {err}"
        ) from err
    return LazySurroundGPOccMapper(checkpoint, **kwargs)
