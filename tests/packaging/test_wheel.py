"""The bundled assets and the registered mappers are found from a built wheel, not only from the editable checkout."""

from __future__ import annotations

import json
import subprocess
import sys
import venv
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def test_wheel_ships_bundled_scenes(tmp_path: Path) -> None:
    wheel_dir = tmp_path / "wheel"
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", str(REPO), "-w", str(wheel_dir)],
        check=True,
        cwd=tmp_path,
    )
    wheels = list(wheel_dir.glob("gpocc_env-*.whl"))
    assert len(wheels) == 1, f"expected one wheel, got {wheels}"

    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=True)
    py = env_dir / "bin" / "python"
    subprocess.run([str(py), "-m", "pip", "install", "-q", "--no-deps", str(wheels[0])], check=True)
    # Run from an unrelated folder so the checkout is not on sys.path: only the wheel can answer.
    probe = (
        "import json, assets, importlib.metadata as md, importlib.util as iu; p = assets.asset_path('scenes');"
        "eps = {e.name: e.value for e in md.entry_points(group='gpocc_env.mappers')};"
        "lazy = iu.find_spec('perception.mapping.lazy').origin;"
        "print(json.dumps({'dir': str(assets.ASSETS_DIR), 'files': sorted(x.name for x in p.iterdir()),"
        " 'mappers': eps, 'lazy': lazy}))"
    )
    out = subprocess.run([str(py), "-c", probe], check=True, capture_output=True, text=True, cwd=tmp_path)
    found = json.loads(out.stdout)
    assert str(env_dir) in found["dir"], f"assets imported from {found['dir']}, not from the installed wheel"
    shipped = {p.name for p in (REPO / "assets" / "scenes").iterdir() if p.suffix in (".glb", ".json")}
    assert shipped, "no bundled scenes in the checkout"
    assert shipped <= set(found["files"]), f"missing from the wheel: {sorted(shipped - set(found['files']))}"
    # mapper="gpocc" is found by name from a fresh install: the wheel declares its entry point.
    assert found["mappers"] == {"gpocc": "perception.mapping.lazy:make_gpocc_mapper"}
    assert str(env_dir) in found["lazy"]
