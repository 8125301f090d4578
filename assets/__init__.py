"""Bundled files (scenes, checkpoints) shipped inside the package.

Found the same way from an editable install and from a built wheel: paths are resolved
relative to this file, never to the current working directory.
"""

from __future__ import annotations

from pathlib import Path

ASSETS_DIR = Path(__file__).resolve().parent


def asset_path(*parts: str) -> Path:
    """Return the path of a bundled file, raising a clear error when it is missing.

    Args:
        *parts: Path components below ``assets/`` (e.g. ``"scenes", "studio"``).

    Raises:
        FileNotFoundError: The file is not bundled; lists what is there instead.
    """
    path = ASSETS_DIR.joinpath(*parts)
    if not path.exists():
        parent = path.parent if path.parent.exists() else ASSETS_DIR
        have = sorted(p.name for p in parent.iterdir() if not p.name.startswith(("_", ".")))
        raise FileNotFoundError(f"bundled asset {path} does not exist; {parent} holds: {have}")
    return path
