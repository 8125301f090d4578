"""``docs/architecture.md`` cites only repository paths and symbols that exist.

The document names modules and symbols so that a newcomer can follow the code with it open; this
test keeps those names true after renames and moves. It reads the document's inline code spans:

- a path (``gpocc_env/envs/explore.py``, ``assets/checkpoints/``) whose first part is a top-level
  folder of the repository must exist;
- a bare file name (``grid.py``) must be the name of some file of the repository;
- a dotted symbol (``gpocc_env.core.grid.VoxelGridSpec``) or ``module:Symbol.attr``
  (``gpocc_env.envs.explore:ExploreEnv.step``) must resolve: the longest dotted prefix that is a
  module of the repository, then each name in the module's or class's body (found with ``ast``,
  without importing anything: the renderer's modules need a GL context), following
  ``from x import y`` re-exports.

- an unqualified class or member (``ExploreEnv._capture``, ``Frame.timestep``) must be a top-level
  class of the library packages with that member (its body, or ``self.<name> = ...`` in a method).

Other spans (``mapper="oracle"``, dict keys, third-party names written with their package, such as
``gymnasium.wrappers.TimeLimit``) and the prose are not checked.
"""

from __future__ import annotations

import ast
import functools
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "docs" / "architecture.md"
TOP_FOLDERS = ("gpocc_env", "perception", "agents", "assets", "benchmarks", "tests", "scripts", "docs")
PACKAGES = ("gpocc_env", "perception", "agents", "assets", "benchmarks")
_CODE_SPAN = re.compile(r"`([^`\n]+)`")
_PATH = re.compile(r"^[\w.\-]+(/[\w.\-]+)*/?$")
_BARE_FILE = re.compile(r"^[\w\-]+\.(py|sh|md|toml)$")
_MEMBER = re.compile(r"^[A-Z]\w*[a-z]\w*(?:\.\w+)*$")  # Class or Class.attr, unqualified
_SYMBOL = re.compile(rf"^(?:{'|'.join(PACKAGES)})(?:\.\w+)*(?::\w+(?:\.\w+)*)?$")


def _spans(text: str) -> list[str]:
    return _CODE_SPAN.findall(text)


def classify(span: str) -> str | None:
    """``"path"``, ``"file"``, ``"symbol"`` or None (not a citation this test checks)."""
    if "/" in span and _PATH.match(span) and span.split("/")[0] in TOP_FOLDERS:
        return "path"
    if _BARE_FILE.match(span):
        return "file"
    if _SYMBOL.match(span):
        return "symbol"
    if _MEMBER.match(span):
        return "member"
    return None


def path_exists(span: str) -> bool:
    return (ROOT / span.rstrip("/")).exists()


@functools.cache
def _repo_file_names() -> frozenset[str]:
    names = set()
    for folder in TOP_FOLDERS:
        names.update(p.name for p in (ROOT / folder).rglob("*") if p.is_file())
    names.update(p.name for p in ROOT.iterdir() if p.is_file())
    return frozenset(names)


def file_name_exists(span: str) -> bool:
    return span in _repo_file_names()


def _module_file(dotted: str) -> Path | None:
    base = ROOT.joinpath(*dotted.split("."))
    for candidate in (base.with_suffix(".py"), base / "__init__.py"):
        if candidate.is_file():
            return candidate
    return None


@functools.cache
def _tree(path: Path) -> ast.Module:
    return ast.parse(path.read_text(encoding="utf-8"))


def _body_names(body: list[ast.stmt]) -> dict[str, ast.AST]:
    """Names bound by the statements of a module or class body (defs, classes, assignments, imports)."""
    names: dict[str, ast.AST] = {}
    for node in body:
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            names[node.name] = node
        elif isinstance(node, ast.Assign):
            for target in node.targets:
                if isinstance(target, ast.Name):
                    names[target.id] = node
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            names[node.target.id] = node
        elif isinstance(node, ast.ImportFrom | ast.Import):
            for alias in node.names:
                names[alias.asname or alias.name.split(".")[0]] = node
        elif isinstance(node, ast.If | ast.Try):  # e.g. names bound under TYPE_CHECKING or try/except
            names.update(_body_names(node.body))
    return names


def _resolve_in_module(module: str, attrs: list[str], depth: int = 0) -> bool:
    path = _module_file(module)
    if path is None or depth > 8:
        return False
    if not attrs:
        return True
    if _module_file(f"{module}.{attrs[0]}") is not None:  # a submodule of a package
        return _resolve_in_module(f"{module}.{attrs[0]}", attrs[1:], depth + 1)
    node = _body_names(_tree(path).body).get(attrs[0])
    if node is None:
        return False
    if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
        alias = next(a for a in node.names if (a.asname or a.name) == attrs[0])
        if node.module.split(".")[0] in PACKAGES:
            return _resolve_in_module(node.module, [alias.name, *attrs[1:]], depth + 1)
        return len(attrs) == 1  # a third-party name: only its presence is checked
    return _resolve_members(node, attrs[1:])


def _class_members(cls: ast.ClassDef) -> dict[str, ast.AST]:
    """A class body's names plus the ``self.<name>`` attributes its methods assign."""
    members = _body_names(cls.body)
    for node in ast.walk(cls):
        targets: list[ast.expr] = []
        if isinstance(node, ast.Assign):
            targets = list(node.targets)
        elif isinstance(node, ast.AnnAssign | ast.AugAssign):
            targets = [node.target]
        for t in targets:
            if isinstance(t, ast.Attribute) and isinstance(t.value, ast.Name) and t.value.id == "self":
                members.setdefault(t.attr, node)
    return members


def _resolve_members(node: ast.AST, attrs: list[str]) -> bool:
    for name in attrs:
        if not isinstance(node, ast.ClassDef):
            return False
        found = _class_members(node).get(name)
        if found is None:
            return False
        node = found
    return True


@functools.cache
def _library_classes() -> dict[str, tuple[ast.ClassDef, ...]]:
    """Every top-level class of the library packages, by name."""
    classes: dict[str, list[ast.ClassDef]] = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            for node in _tree(path).body:
                if isinstance(node, ast.ClassDef):
                    classes.setdefault(node.name, []).append(node)
    return {name: tuple(nodes) for name, nodes in classes.items()}


def member_resolves(span: str) -> bool:
    """Whether ``Class`` or ``Class.attr...`` names a class of the library (one of that name) and its member."""
    name, *attrs = span.split(".")
    return any(_resolve_members(cls, attrs) for cls in _library_classes().get(name, ()))


def symbol_resolves(span: str) -> bool:
    """Whether a dotted symbol or ``module:Symbol.attr`` names something in the repository."""
    if ":" in span:
        module, _, rest = span.partition(":")
        return _resolve_in_module(module, rest.split("."))
    parts = span.split(".")
    for cut in range(len(parts), 0, -1):
        if _module_file(".".join(parts[:cut])) is not None:
            return _resolve_in_module(".".join(parts[:cut]), parts[cut:])
    return False


CHECKS = {"path": path_exists, "file": file_name_exists, "symbol": symbol_resolves, "member": member_resolves}


def _citations() -> dict[str, list[str]]:
    found: dict[str, list[str]] = {kind: [] for kind in CHECKS}
    for span in _spans(DOC.read_text(encoding="utf-8")):
        kind = classify(span)
        if kind is not None and span not in found[kind]:
            found[kind].append(span)
    return found


def test_the_doc_cites_paths_and_symbols() -> None:
    # Guards the extraction: a change of citation style that this test no longer sees fails here.
    found = _citations()
    assert len(found["path"]) >= 40, found["path"]
    assert len(found["symbol"]) >= 100, len(found["symbol"])
    assert len(found["file"]) >= 20, found["file"]
    assert len(found["member"]) >= 20, found["member"]


@pytest.mark.parametrize("kind", sorted(CHECKS))
def test_every_citation_exists(kind: str) -> None:
    missing = [span for span in _citations()[kind] if not CHECKS[kind](span)]
    assert not missing, f"docs/architecture.md cites {kind}s that do not exist: {missing}"


@pytest.mark.parametrize(
    ("span", "kind", "exists"),
    [
        ("gpocc_env/envs/explore.py", "path", True),
        ("gpocc_env/envs/no_such_module.py", "path", False),
        ("gpocc_env/scenes/loaders/", "path", True),
        ("grid.py", "file", True),
        ("no_such_file.py", "file", False),
        ("gpocc_env.envs.explore:ExploreEnv.step", "symbol", True),
        ("gpocc_env.envs.explore:ExploreEnv.no_such_method", "symbol", False),
        ("gpocc_env.core.grid.VoxelGridSpec.around_bounds", "symbol", True),
        ("gpocc_env.core.grid.NoSuchThing", "symbol", False),
        ("gpocc_env.voxels.voxelize_scene", "symbol", True),  # a re-export of the package
        ("perception.mapping.gpocc_mapper.GPOccMapperConfig.occupancy_threshold", "symbol", True),
        ("perception.no_such_package.thing", "symbol", False),
        ("gpocc_env.core.grid.VOXEL_SIZE.real", "symbol", False),  # a constant has no members here
        ("ExploreEnv._capture", "member", True),
        ("ExploreEnv._world", "member", True),  # assigned in a method: self._world = None
        ("Episode.steps", "member", True),  # a dataclass field
        ("ExploreEnv._no_such_thing", "member", False),
        ("NoSuchClass", "member", False),
        ("Frame.timestep", "member", True),
        # moved or renamed: the config base, the train configs, the camera rig, the walker
        ("gpocc_env.core.config.StrictConfig", "symbol", True),
        ("perception.training.config.TrainConfig", "symbol", False),  # now OccupancyTrainConfig
        ("agents.sb3.config.PolicyTrainConfig", "symbol", True),
        ("gpocc_env.core.config.check_known_keys", "symbol", False),
        ("gpocc_env.render.config:CameraConfig.yaw_offsets_rad", "symbol", True),
        ("gpocc_env.agent.walker.ForwardUntilBlocked", "symbol", True),
    ],
)
def test_the_checks_tell_real_from_missing(span: str, kind: str, exists: bool) -> None:
    assert classify(span) == kind
    assert CHECKS[kind](span) is exists


def test_non_citations_are_left_alone() -> None:
    for span in (
        'gymnasium.make("GPOcc/Explore-v0")',
        "GPOcc/Explore-v0",
        'mapper="oracle"',
        "gymnasium.Env",
        "iou",
    ):
        assert classify(span) is None, span


def test_readme_points_to_the_doc() -> None:
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert "docs/architecture.md" in readme
    assert "design.md" not in readme


def test_code_cites_the_doc_not_outside_files_or_issue_numbers() -> None:
    """Comments and docstrings cite documents in the repository (the project's rule)."""
    cited_outside, issue_numbers = [], []
    for package in ("gpocc_env", "perception", "agents", "benchmarks", "scripts"):
        for path in sorted((ROOT / package).rglob("*.py")):
            for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
                where = f"{path.relative_to(ROOT)}:{n}"
                if "design.md" in line:
                    cited_outside.append(where)
                if re.search(r"\(issues? \d+|\bissues? \d+[,)]", line):
                    issue_numbers.append(where)
    assert cited_outside == [], "cite docs/architecture.md instead of design.md"
    assert issue_numbers == [], "cite a document in the repository, not an issue number"
