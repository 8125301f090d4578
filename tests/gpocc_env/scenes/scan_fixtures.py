"""A tiny scanned room as quads, with the labels of every public vocabulary, and writers of the scan layouts.

The room is 4 x 3 x 2.5 m (z up, metres): a floor and a ceiling of 0.5 m quads, four walls, a
table, a chair and a cabinet as closed boxes of quads. Every quad carries its class in each
vocabulary (NYU40, mpcat40, a free-text name) and its object instance.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import trimesh

from gpocc_env.core.classes import ClassId
from gpocc_env.scenes.loaders.scans.build import scene_from_face_classes
from gpocc_env.scenes.scene import SemanticScene

# name, our class, NYU40 id, mpcat40 index
KINDS = {
    "floor": (ClassId.FLOOR, 2, 2),
    "ceiling": (ClassId.CEILING, 22, 17),
    "wall": (ClassId.WALL, 1, 1),
    "table": (ClassId.TABLE, 7, 5),
    "chair": (ClassId.CHAIR, 5, 3),
    "cabinet": (ClassId.FURNITURE, 3, 7),
}
SIZE = (4.0, 3.0, 2.5)


def _grid(origin, u, v, nu, nv):
    """Vertices ``[(nu+1)(nv+1), 3]`` and quads ``[nu*nv, 4]`` (counter-clockwise seen from u x v) of a plane."""
    i, j = np.meshgrid(np.arange(nu + 1), np.arange(nv + 1), indexing="ij")
    verts = np.asarray(origin) + i.reshape(-1, 1) / nu * np.asarray(u) + j.reshape(-1, 1) / nv * np.asarray(v)
    idx = (i * (nv + 1) + j)[:-1, :-1].reshape(-1)
    quads = np.stack([idx, idx + (nv + 1), idx + (nv + 1) + 1, idx + 1], axis=1)
    return verts, quads


def _box(lo, hi):
    """The 6 outward quads of an axis-aligned box."""
    x0, y0, z0 = lo
    x1, y1, z1 = hi
    v = np.array([[x0, y0, z0], [x1, y0, z0], [x1, y1, z0], [x0, y1, z0],
                  [x0, y0, z1], [x1, y0, z1], [x1, y1, z1], [x0, y1, z1]], dtype=np.float64)  # fmt: skip
    q = np.array([[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]])
    return v, q


def scan_room() -> dict[str, np.ndarray]:
    """``vertices [V, 3]``, ``quads [P, 4]``, ``kind [P]`` (index into :data:`KINDS`), ``instance [P]``, ``colors [V, 3]``."""
    sx, sy, sz = SIZE
    pieces = [
        ("floor", _grid([0, 0, 0], [sx, 0, 0], [0, sy, 0], 8, 6)),
        ("ceiling", _grid([0, 0, sz], [0, sy, 0], [sx, 0, 0], 6, 8)),  # faces down
        ("wall", _grid([0, 0, 0], [0, 0, sz], [sx, 0, 0], 5, 8)),  # y = 0, faces +y
        ("wall", _grid([0, sy, 0], [sx, 0, 0], [0, 0, sz], 8, 5)),
        ("wall", _grid([0, 0, 0], [0, sy, 0], [0, 0, sz], 6, 5)),  # x = 0, faces +x
        ("wall", _grid([sx, 0, 0], [0, 0, sz], [0, sy, 0], 5, 6)),
        ("table", _box([2.5, 1.8, 0.0], [3.3, 2.4, 0.75])),
        ("chair", _box([1.0, 1.0, 0.0], [1.4, 1.4, 0.9])),
        ("cabinet", _box([0.2, 2.4, 0.0], [1.2, 2.9, 1.6])),
    ]
    names = list(KINDS)
    verts, quads, kind, inst = [], [], [], []
    offset = 0
    for n, (name, (v, q)) in enumerate(pieces, start=1):
        verts.append(v)
        quads.append(q + offset)
        kind += [names.index(name)] * len(q)
        inst += [n] * len(q)
        offset += len(v)
    v = np.concatenate(verts)
    rng = np.random.default_rng(0)
    return {
        "vertices": v,
        "quads": np.concatenate(quads),
        "kind": np.asarray(kind),
        "instance": np.asarray(inst),
        "colors": rng.integers(60, 200, (len(v), 3)).astype(np.uint8),
    }


def triangles(quads: np.ndarray) -> np.ndarray:
    """``[2P, 3]`` the fan triangulation of quads (polygon-ordered, as the PLY reader gives it)."""
    return np.stack([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]], axis=1).reshape(-1, 3)


def reference_scene(room: dict[str, np.ndarray]) -> SemanticScene:
    """The room with the classes it was built with (what every loader must reproduce)."""
    classes = np.array([int(KINDS[k][0]) for k in KINDS])[np.repeat(room["kind"], 2)]
    return scene_from_face_classes(
        room["vertices"], triangles(room["quads"]), classes, room["colors"], Path("ref"), "ref", {}
    )


def write_ply(
    path: Path,
    vertices: np.ndarray,
    polys: np.ndarray,
    vertex_props: dict[str, np.ndarray] | None = None,
    face_props: dict[str, np.ndarray] | None = None,
    binary: bool = True,
) -> Path:
    """A PLY with ``x, y, z`` (float), extra vertex properties, polygons and extra face properties."""
    vertex_props = vertex_props or {}
    face_props = face_props or {}
    kinds = {"u1": "uchar", "i4": "int", "u2": "ushort", "f4": "float", "i2": "short"}
    vcols = [
        ("x", vertices[:, 0].astype("<f4")),
        ("y", vertices[:, 1].astype("<f4")),
        ("z", vertices[:, 2].astype("<f4")),
    ]
    vcols += [(k, np.asarray(a)) for k, a in vertex_props.items()]
    fcols = [(k, np.asarray(a)) for k, a in face_props.items()]
    header = [
        "ply",
        f"format {'binary_little_endian' if binary else 'ascii'} 1.0",
        f"element vertex {len(vertices)}",
    ]
    header += [f"property {kinds[a.dtype.str[1:]]} {k}" for k, a in vcols]
    header += [f"element face {len(polys)}", "property list uchar int vertex_indices"]
    header += [f"property {kinds[a.dtype.str[1:]]} {k}" for k, a in fcols]
    header += ["end_header"]
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as f:
        f.write(("\n".join(header) + "\n").encode())
        if binary:
            vdt = np.dtype([(k, "<" + a.dtype.str[1:]) for k, a in vcols])
            rec = np.empty(len(vertices), dtype=vdt)
            for k, a in vcols:
                rec[k] = a
            f.write(rec.tobytes())
            k = polys.shape[1]
            fdt = np.dtype(
                [("n", "u1"), ("idx", "<i4", (k,))] + [(n, "<" + a.dtype.str[1:]) for n, a in fcols]
            )
            frec = np.empty(len(polys), dtype=fdt)
            frec["n"], frec["idx"] = k, polys
            for n, a in fcols:
                frec[n] = a
            f.write(frec.tobytes())
        else:
            for i in range(len(vertices)):
                f.write((" ".join(str(a[i]) for _, a in vcols) + "\n").encode())
            for i in range(len(polys)):
                row = [str(polys.shape[1]), *map(str, polys[i]), *(str(a[i]) for _, a in fcols)]
                f.write((" ".join(row) + "\n").encode())
    return path


def write_replica(root: Path, room: dict[str, np.ndarray]) -> Path:
    """``root/mesh.ply`` + ``habitat/mesh_semantic.ply`` (quads, per-face ``object_id``) + ``habitat/info_semantic.json``."""
    names = list(KINDS)
    c = room["colors"]
    colour_props = {"red": c[:, 0], "green": c[:, 1], "blue": c[:, 2]}
    write_ply(root / "mesh.ply", room["vertices"], room["quads"], colour_props)
    write_ply(
        root / "habitat" / "mesh_semantic.ply",
        room["vertices"],
        room["quads"],
        colour_props,
        {"object_id": room["instance"].astype("<i4")},
    )
    objects = []
    for inst in np.unique(room["instance"]):
        name = names[int(room["kind"][room["instance"] == inst][0])]
        objects.append({"id": int(inst), "class_id": names.index(name) + 1, "class_name": name})
    classes = [{"id": i + 1, "name": n} for i, n in enumerate(names)]
    (root / "habitat" / "info_semantic.json").write_text(json.dumps({"classes": classes, "objects": objects}))
    return root


def write_scannet(folder: Path, scene: str, room: dict[str, np.ndarray]) -> Path:
    """``<scene>_vh_clean_2.ply`` (photo colours) and ``<scene>_vh_clean_2.labels.ply`` (NYU40 per vertex, palette colours)."""
    nyu = np.array([KINDS[k][1] for k in KINDS])
    # A vertex belongs to one piece only (pieces share no vertices), so its label is its piece's.
    vlabel = np.zeros(len(room["vertices"]), dtype="<u2")
    vlabel[room["quads"].reshape(-1)] = np.repeat(nyu[room["kind"]], 4)
    c = room["colors"]
    tri = triangles(room["quads"])
    write_ply(
        folder / f"{scene}_vh_clean_2.ply",
        room["vertices"],
        tri,
        {"red": c[:, 0], "green": c[:, 1], "blue": c[:, 2]},
    )
    palette = (vlabel.astype(np.int64)[:, None] * np.array([37, 91, 53]) % 255).astype(np.uint8)
    write_ply(
        folder / f"{scene}_vh_clean_2.labels.ply",
        room["vertices"],
        tri,
        {"red": palette[:, 0], "green": palette[:, 1], "blue": palette[:, 2], "label": vlabel},
    )
    return folder / f"{scene}_vh_clean_2.labels.ply"


def write_matterport(house_dir: Path, house: str, room: dict[str, np.ndarray]) -> Path:
    """``house_segmentations/<house>.ply`` (face ``material_id``, ``segment_id``, ``category_id``) + ``category_mapping.tsv``."""
    names = list(KINDS)
    columns = ["index", "raw_category", "category", "count", "nyuId", "nyu40id", "eigen13id", "nyu40class",
               "eigen13class", "ModelNet40", "ModelNet10", "ShapeNetCore55", "synset", "wnsynsetid",
               "wnsynsetkey", "mpcat40index", "mpcat40"]  # fmt: skip
    rows = ["\t".join(columns)]
    for i, n in enumerate(names, start=1):  # raw names unknown to our rules: only the mpcat40 column decides
        row = {c: "" for c in columns}
        row.update(index=str(i), raw_category=f"thing {i}", category=f"thing {i}", count="1",
                   nyu40id=str(KINDS[n][1]), mpcat40index=str(KINDS[n][2]), mpcat40=n)  # fmt: skip
        rows.append("\t".join(row[c] for c in columns))
    (house_dir / "category_mapping.tsv").parent.mkdir(parents=True, exist_ok=True)
    (house_dir / "category_mapping.tsv").write_text("\n".join(rows) + "\n")
    tri = triangles(room["quads"])
    per_tri = np.repeat(room["kind"], 2) + 1
    c = room["colors"]
    return write_ply(
        house_dir / "house_segmentations" / f"{house}.ply",
        room["vertices"],
        tri,
        {"red": c[:, 0], "green": c[:, 1], "blue": c[:, 2]},
        {
            "material_id": np.zeros(len(tri), "<i4"),
            "segment_id": np.repeat(room["instance"], 2).astype("<i4"),
            "category_id": per_tri.astype("<i4"),
        },
    )


def write_hm3d(folder: Path, scene_id: str, room: dict[str, np.ndarray]) -> Path:
    """``<id>.basis.glb`` (geometry), ``<id>.semantic.glb`` (instance colours, y up) and ``<id>.semantic.txt``."""
    names = list(KINDS)
    y_up = room["vertices"][:, [0, 2, 1]] * np.array([1.0, 1.0, -1.0])  # z-up world -> glTF y up
    tri = triangles(room["quads"])  # a rotation about x: the winding keeps its meaning
    inst_of_vertex = np.zeros(len(y_up), dtype=np.int64)
    inst_of_vertex[room["quads"].reshape(-1)] = np.repeat(room["instance"], 4)
    colours = {int(i): (int(i) * 40503) & 0xFFFFFF for i in np.unique(room["instance"])}
    rgb = np.array(
        [[(colours[i] >> 16) & 255, (colours[i] >> 8) & 255, colours[i] & 255] for i in inst_of_vertex]
    )
    semantic = trimesh.Trimesh(
        y_up, tri, vertex_colors=np.c_[rgb, np.full(len(rgb), 255)].astype(np.uint8), process=False
    )
    folder.mkdir(parents=True, exist_ok=True)
    trimesh.Scene(semantic).export(folder / f"{scene_id}.semantic.glb")
    trimesh.Scene(trimesh.Trimesh(y_up, tri, process=False)).export(folder / f"{scene_id}.basis.glb")
    lines = ["HM3D Semantic Annotations"]
    for inst, colour in colours.items():
        name = names[int(room["kind"][room["instance"] == inst][0])]
        lines.append(f'{inst},{colour:06X},"{name}",0')
    (folder / f"{scene_id}.semantic.txt").write_text("\n".join(lines) + "\n")
    return folder / f"{scene_id}.basis.glb"
