"""Write the foreign scenes into assets/scenes/foreign/ (or --out), or --check that they regenerate identically.

Usage: .venv/bin/python scripts/make_foreign_scenes.py [--out DIR] [--check]
"""

from __future__ import annotations

import argparse
import hashlib
import sys
import tempfile
from pathlib import Path

from gpocc_env.scenes.foreign import FOREIGN_DIR, write_foreign_scenes


def _digest(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--out", type=Path, default=FOREIGN_DIR, help="output folder (default: assets/scenes/foreign)"
    )
    parser.add_argument("--check", action="store_true", help="regenerate into a temp dir and compare bytes")
    args = parser.parse_args(argv)
    if not args.check:
        for glb in write_foreign_scenes(args.out):
            size = glb.stat().st_size + glb.with_suffix(".json").stat().st_size
            print(f"wrote {glb} (+ .json), {size / 1e3:.0f} kB")
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        bad = []
        for glb in write_foreign_scenes(tmp):
            for new in (glb, glb.with_suffix(".json")):
                old = args.out / new.name
                if not old.is_file() or _digest(old) != _digest(new):
                    bad.append(old.name)
    if bad:
        print(f"differ from a fresh build: {bad}; run scripts/make_foreign_scenes.py to rewrite them")
        return 1
    print(f"{args.out}: every foreign scene regenerates byte for byte")
    return 0


if __name__ == "__main__":
    sys.exit(main())
