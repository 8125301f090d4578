"""A small PLY reader on numpy: every property of every element, polygons fanned into triangles.

Scan formats keep their labels in PLY properties (ScanNet's per-vertex ``label``, Replica's and
Matterport3D's per-face ``object_id`` / ``category_id``). trimesh keeps those only in a metadata
copy that ``submesh`` / ``split`` duplicate into every piece (gigabytes on a 300k-face scan), and
it triangulates Replica's quads without saying which triangle came from which face. This reader
returns plain arrays, maps each triangle back to its polygon, and refuses files shorter than their
header promises (a truncated download) instead of loading part of them.

Binary faces whose polygons all have the same vertex count (every scan format here) are read with
one structured numpy view; mixed polygons take a slower per-face walk.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gpocc_env.scenes.errors import SceneLoadError

_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
    "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}  # fmt: skip
FACE_LIST_NAMES = ("vertex_indices", "vertex_index")


@dataclass
class PlyElement:
    """One element of a PLY header: its name, count and properties ``(name, dtype, list count dtype or None)``."""

    name: str
    count: int
    properties: list[tuple[str, str, str | None]] = field(default_factory=list)


@dataclass
class PlyData:
    """What :func:`read_ply` returns.

    Attributes:
        vertex: Vertex properties by name, each ``[V]``.
        face: Scalar face properties by name, each ``[P]`` (one value per polygon).
        triangles: ``[F, 3]`` int64 vertex indices (polygons fanned into triangles).
        polygon_of: ``[F]`` int64 polygon index of each triangle (to read ``face`` properties per triangle).
        comments: The header's comment lines.
    """

    vertex: dict[str, np.ndarray]
    face: dict[str, np.ndarray]
    triangles: np.ndarray
    polygon_of: np.ndarray
    comments: list[str]

    @property
    def vertices(self) -> np.ndarray:
        """``[V, 3]`` float64 positions in the file's frame and unit."""
        return np.stack([self.vertex[k].astype(np.float64) for k in ("x", "y", "z")], axis=1)

    def vertex_colors(self) -> np.ndarray | None:
        """``[V, 3]`` uint8 colours (``red`` / ``green`` / ``blue``, or ``r`` / ``g`` / ``b``), or None."""
        for names in (
            ("red", "green", "blue"),
            ("r", "g", "b"),
            ("diffuse_red", "diffuse_green", "diffuse_blue"),
        ):
            if all(n in self.vertex for n in names):
                rgb = np.stack([self.vertex[n] for n in names], axis=1)
                if rgb.dtype.kind == "f":
                    rgb = np.clip(rgb * 255.0 if rgb.max() <= 1.0 else rgb, 0, 255)
                return rgb.astype(np.uint8)
        return None

    def face_values(self, name: str) -> np.ndarray:
        """``[F]`` the face property ``name`` per triangle."""
        return self.face[name][self.polygon_of]


def _parse_header(f, path: Path) -> tuple[str, list[PlyElement], list[str]]:
    if f.readline().strip() != b"ply":
        raise SceneLoadError(f"{path}: not a PLY file (no 'ply' magic line)", "unreadable")
    fmt, elements, comments = "", [], []
    while True:
        raw = f.readline()
        if not raw:
            raise SceneLoadError(f"{path}: PLY header has no 'end_header' (truncated file?)", "unreadable")
        words = raw.decode("latin-1").split()
        if not words:
            continue
        if words[0] == "end_header":
            break
        if words[0] == "format":
            fmt = words[1]
        elif words[0] in ("comment", "obj_info"):
            comments.append(" ".join(words[1:]))
        elif words[0] == "element":
            elements.append(PlyElement(words[1], int(words[2])))
        elif words[0] == "property" and elements:
            if words[1] == "list":
                elements[-1].properties.append((words[4], _dtype(words[3], path), _dtype(words[2], path)))
            else:
                elements[-1].properties.append((words[2], _dtype(words[1], path), None))
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise SceneLoadError(f"{path}: unsupported PLY format {fmt!r}", "unreadable")
    return fmt, elements, comments


def _dtype(name: str, path: Path) -> str:
    if name not in _TYPES:
        raise SceneLoadError(f"{path}: unknown PLY property type {name!r}", "unreadable")
    return _TYPES[name]


def _truncated(path: Path, what: str) -> SceneLoadError:
    return SceneLoadError(
        f"{path}: the file is truncated ({what}); download or export it again", "unreadable"
    )


def _read_binary(f, path: Path, element: PlyElement, endian: str) -> tuple[dict, np.ndarray | None]:
    """Scalar properties ``{name: [N]}`` and the list property ``[N, k]`` (or None) of one element."""
    props = element.properties
    lists = [p for p in props if p[2] is not None]
    if not lists:
        dt = np.dtype([(n, endian + t) for n, t, _ in props])
        buf = f.read(dt.itemsize * element.count)
        if len(buf) < dt.itemsize * element.count:
            raise _truncated(
                path, f"{element.count} {element.name}s announced, {len(buf) // dt.itemsize} present"
            )
        arr = np.frombuffer(buf, dtype=dt)
        return {n: arr[n] for n, _, _ in props}, None
    if len(lists) > 1 or props[0][2] is None:
        raise SceneLoadError(
            f"{path}: PLY element {element.name!r} has a list property that is not its first; not supported",
            "unsupported",
        )
    name, item_t, count_t = props[0]
    start = f.tell()
    head = f.read(np.dtype(count_t).itemsize)
    if element.count == 0:
        return {n: np.zeros(0) for n, _, _ in props[1:]}, np.zeros((0, 3), dtype=np.int64)
    if not head:
        raise _truncated(path, f"no {element.name} data")
    k = int(np.frombuffer(head, dtype=endian + count_t)[0])
    f.seek(start)
    dt = np.dtype(
        [("_n", endian + count_t), (name, endian + item_t, (k,))] + [(n, endian + t) for n, t, _ in props[1:]]
    )
    rest = f.read()
    n_fixed = min(len(rest) // dt.itemsize, element.count)
    arr = np.frombuffer(rest[: n_fixed * dt.itemsize], dtype=dt)
    if n_fixed == element.count and np.all(arr["_n"] == k):
        return {n: arr[n] for n, _, _ in props[1:]}, arr[name].astype(np.int64)
    return _read_binary_mixed(rest, path, element, endian)


def _read_binary_mixed(buf: bytes, path: Path, element: PlyElement, endian: str) -> tuple[dict, np.ndarray]:
    """Per-face walk for polygons of mixed sizes (fanned to triangles here, all polygons padded to the largest)."""
    _, item_t, count_t = element.properties[0]
    scal = [(n, np.dtype(endian + t)) for n, t, _ in element.properties[1:]]
    cdt, idt = np.dtype(endian + count_t), np.dtype(endian + item_t)
    pos, polys = 0, []
    values: dict[str, list] = {n: [] for n, _ in scal}
    for _ in range(element.count):
        if pos + cdt.itemsize > len(buf):
            raise _truncated(path, f"{element.count} faces announced, {len(polys)} present")
        k = int(np.frombuffer(buf, cdt, 1, pos)[0])
        pos += cdt.itemsize
        if pos + k * idt.itemsize > len(buf):
            raise _truncated(path, f"{element.count} faces announced, {len(polys)} present")
        polys.append(np.frombuffer(buf, idt, k, pos).astype(np.int64))
        pos += k * idt.itemsize
        for n, dt in scal:
            if pos + dt.itemsize > len(buf):
                raise _truncated(path, f"{element.count} faces announced, {len(polys)} present")
            values[n].append(np.frombuffer(buf, dt, 1, pos)[0])
            pos += dt.itemsize
    width = max((len(p) for p in polys), default=3)
    out = np.full((len(polys), width), -1, dtype=np.int64)
    for i, p in enumerate(polys):
        out[i, : len(p)] = p
    return {n: np.asarray(v) for n, v in values.items()}, out


def _read_ascii(f, path: Path, element: PlyElement) -> tuple[dict, np.ndarray | None]:
    rows = []
    for i in range(element.count):
        line = f.readline()
        if not line:
            raise _truncated(path, f"{element.count} {element.name}s announced, {i} present")
        rows.append(line.split())
    props = element.properties
    if props and props[0][2] is not None:
        width = max((int(r[0]) for r in rows), default=3)
        polys = np.full((len(rows), width), -1, dtype=np.int64)
        scal: dict[str, list] = {n: [] for n, _, _ in props[1:]}
        for i, r in enumerate(rows):
            k = int(r[0])
            polys[i, :k] = [int(v) for v in r[1 : 1 + k]]
            for j, (n, _, _) in enumerate(props[1:]):
                scal[n].append(float(r[1 + k + j]))
        types = {n: t for n, t, _ in props[1:]}
        return {n: np.asarray(v, dtype=np.float64).astype(types[n]) for n, v in scal.items()}, polys
    table = np.asarray(rows, dtype=np.float64).reshape(len(rows), len(props))
    return {n: table[:, j].astype(t) for j, (n, t, _) in enumerate(props)}, None


def _fan(polys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``[P, k]`` polygons (padded with -1) -> ``([F, 3] triangles, [F] polygon index)`` by fans from corner 0."""
    if polys.shape[1] == 3:
        return polys, np.arange(len(polys), dtype=np.int64)
    tris, owners = [], []
    for j in range(1, polys.shape[1] - 1):
        keep = polys[:, j + 1] >= 0
        tris.append(np.stack([polys[keep, 0], polys[keep, j], polys[keep, j + 1]], axis=1))
        owners.append(np.flatnonzero(keep))
    owner = np.concatenate(owners)
    order = np.argsort(owner, kind="stable")  # keep a polygon's triangles together, in file order
    return np.concatenate(tris)[order], owner[order]


def read_ply(path: str | Path) -> PlyData:
    """Read a PLY mesh (ASCII or binary) into arrays.

    Raises:
        SceneLoadError: Not a PLY file, an unsupported layout, a truncated file, or face indices past
            the vertex count (``reason="unreadable"``).
    """
    path = Path(path)
    with open(path, "rb") as f:
        fmt, elements, comments = _parse_header(f, path)
        endian = {"binary_little_endian": "<", "binary_big_endian": ">"}.get(fmt, "")
        data: dict[str, tuple[dict, np.ndarray | None]] = {}
        for element in elements:
            if fmt == "ascii":
                data[element.name] = _read_ascii(f, path, element)
            else:
                data[element.name] = _read_binary(f, path, element, endian)
    vertex = data.get("vertex", ({}, None))[0]
    if not all(k in vertex for k in ("x", "y", "z")):
        raise SceneLoadError(f"{path}: PLY has no vertex x / y / z properties", "unreadable")
    face_scalars, polys = data.get("face", ({}, None))
    if polys is None:
        polys = np.zeros((0, 3), dtype=np.int64)
    triangles, polygon_of = _fan(polys)
    n_vertices = len(vertex["x"])
    if len(triangles) and (triangles.max() >= n_vertices or triangles.min() < 0):
        raise SceneLoadError(
            f"{path}: faces refer to vertex {int(triangles.max())} but the file has {n_vertices} vertices "
            "(truncated or damaged file)",
            "unreadable",
        )
    return PlyData(dict(vertex), dict(face_scalars), triangles, polygon_of, comments)
