"""Write the bundled scenes into assets/scenes/ (or --out), or --check that they regenerate identically.

Usage: .venv/bin/python scripts/make_bundled_scenes.py [--out DIR] [--check]
"""

from __future__ import annotations

import argparse
import hashlib
import sys
import tempfile
from pathlib import Path

from gpocc_env.scenes.bundled import RECIPES, SCENES_DIR, write_bundled_scenes


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=SCENES_DIR, help="output folder (default: assets/scenes)")
    parser.add_argument("--check", action="store_true", help="regenerate into a temp dir and compare bytes")
    args = parser.parse_args(argv)
    if not args.check:
        for glb in write_bundled_scenes(args.out):
            size = glb.stat().st_size + glb.with_suffix(".json").stat().st_size
            print(f"wrote {glb} (+ .json), {size / 1e3:.0f} kB")
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        write_bundled_scenes(tmp)
        bad = []
        for recipe in RECIPES:
            for suffix in (".glb", ".json"):
                have, fresh = args.out / f"{recipe.name}{suffix}", Path(tmp) / f"{recipe.name}{suffix}"
                if not have.is_file() or _digest(have) != _digest(fresh):
                    bad.append(have.name)
    print("bundled scenes are up to date" if not bad else f"out of date: {bad} (rerun without --check)")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
