"""The mapper registry: one table of names, packages add theirs by entry point or at run time."""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest

from gpocc_env.core.grid import VoxelGridSpec
from gpocc_env.mappers import (
    MapperBase,
    OracleMapper,
    ProtocolMapper,
    make_mapper,
    mapper_names,
    register_mapper,
)
from gpocc_env.mappers.registry import ENTRY_POINT_GROUPS

ROOT = Path(__file__).resolve().parents[3]
GRID = VoxelGridSpec(origin=np.zeros(3), voxel_size=0.5, shape=(2, 2, 2))


class _Plain:
    """Only the five protocol methods."""

    def reset(self, scene_grid):
        self.grid = scene_grid

    def update(self, frames):
        pass

    def occupancy(self, region=None):
        out = np.zeros((*GRID.shape, 12), np.float32)
        out[..., 3] = 1.0
        return out

    def observed(self, region=None):
        return np.ones(GRID.shape, bool)

    def close(self):
        pass


def test_names_come_from_the_table_and_the_installed_entry_points():
    assert {"oracle", "gpocc"} <= set(mapper_names())  # gpocc: the perception package's entry point
    # gpocc: the perception package's street entry point (perception.drive.mapper)
    assert set(mapper_names("street")) == {"oracle", "backprojection", "gpocc"}
    assert ENTRY_POINT_GROUPS["indoor"] == "gpocc_env.mappers"


def test_register_mapper_and_protocol_objects():
    register_mapper("plain-test", lambda **kw: ProtocolMapper(_Plain()))
    assert "plain-test" in mapper_names()
    m = make_mapper("plain-test")
    assert isinstance(m, MapperBase) and not m.needs_labels and m.columns(slice(0, 1)) is None
    with pytest.raises(ValueError, match="built-in"):
        register_mapper("oracle", OracleMapper)
    wrapped = make_mapper(_Plain())
    assert isinstance(wrapped, ProtocolMapper)
    wrapped.reset(GRID)
    assert (wrapped.labels() == 3).all()  # default labels: the argmax of occupancy
    assert wrapped.shared_trace_labels(OracleMapper().config.raycast) is None  # defaults of the base
    with pytest.raises(ValueError, match="does not implement"):
        make_mapper(object())


def test_gpocc_env_never_names_the_perception_package():
    """gpocc_env finds the learned mapper through the registry; it imports nothing from perception."""
    offenders = []
    for path in sorted((ROOT / "gpocc_env").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            offenders += [f"{path.relative_to(ROOT)}: {n}" for n in names if n.split(".")[0] == "perception"]
    assert offenders == []


def _imported_modules(package: str) -> dict[str, set[str]]:
    """``file -> modules it imports`` for every file of ``package`` (all imports, TYPE_CHECKING ones too)."""
    out = {}
    for path in sorted((ROOT / package).rglob("*.py")):
        names = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.module:
                names.add(node.module)
        out[str(path.relative_to(ROOT))] = names
    return out


def test_render_and_mappers_share_the_trace_module_without_importing_each_other():
    render = {
        f: n for f, n in _imported_modules("gpocc_env/render").items() if any("mappers" in m for m in n)
    }
    mappers = {
        f: n for f, n in _imported_modules("gpocc_env/mappers").items() if any(".render" in m for m in n)
    }
    assert render == {} and mappers == {}


def test_the_envs_call_the_mapper_hooks_without_probing():
    """No ``getattr(<mapper>, ...)`` nor ``isinstance(<mapper>, <a mapper class>)`` in the envs."""
    probes = []
    for path in sorted((ROOT / "gpocc_env" / "envs").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.args:
                first = ast.unparse(node.args[0])
                if node.func.id in ("getattr", "hasattr") and "mapper" in first:
                    probes.append(f"{path.name}: {ast.unparse(node)}")
                if (
                    node.func.id == "isinstance"
                    and "mapper" in first
                    and "Mapper" in ast.unparse(node.args[1])
                ):
                    probes.append(f"{path.name}: {ast.unparse(node)}")
    assert probes == []
