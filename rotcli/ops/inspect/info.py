"""``rotcli info``: what a mesh file holds, as a stable JSON-able dict.

Schema (every key always present; numbers are float64, non-finite ones become
``None``)::

    {"file": str, "format": "stl"|"obj"|"gltf"|"glb"|..., "encoding": str|None,
     "geometry": "decoded" | "compressed (not decoded): EXT[, EXT] (why)",
     "counts": {"vertices", "faces", "meshes", "instances", "nodes",
                "materials", "textures", "animations", "skins"},
     "bounds": {"min", "max", "center", "centroid"} | None,
     "meshes": [{"name", "node", "vertices", "faces", "closed", "volume",
                 "signed_volume", "area", "genus", "components", "status",
                 "topology"}]}

- ``meshes`` has one row per triangle-mesh instance in world space (a glTF
  primitive placed by a node, an OBJ object, an STL solid); ``counts.meshes``
  is the number of glTF meshes in the JSON (for other formats, the number of
  rows) and ``counts.instances`` the number of rows.
- ``vertices`` are the vertices as stored (a glTF primitive's POSITION count,
  an OBJ's as trimesh loads it, split along seams); an STL has no shared vertices, so its count is the
  distinct corner positions. ``faces`` are triangles.
- Bounds are world space; ``center`` is the bounding-box centre and
  ``centroid`` the mean of the distinct positions
  (:func:`rotcli.ops.scene.pivot.pivot_point`, the same points ``--pivot`` uses).
- ``topology`` says how closedness (and so genus and volume) was decided:
  ``"manifold3d"``, or ``"edges"`` for a mesh past
  :func:`rotcli.ops.inspect.manifold.manifold_face_limit` faces (a sorted half-edge
  list, :mod:`rotcli.ops.inspect.topology`; volume and area then from numpy in
  float64); ``None`` for compressed geometry.
- Draco, meshopt and quantized glTF is decoded (:mod:`rotcli.formats.gltf_decode`).
  Where a decoder is missing (Draco without ``rotcli[draco]``), ``geometry``
  names the primitive and the extra, counts come from the accessors, the rows
  carry ``status`` ``"compressed (not decoded)"`` and ``None`` measures, and
  ``bounds`` is ``None``.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any

import numpy as np

from rotcli.core.bounds import column_bounds
from rotcli.errors import InputError
from rotcli.ops.inspect.manifold import analyse
from rotcli.ops.run.side_by_side import side_by_side
from rotcli.ops.scene import gltf_scene, meshes as mesh_io
from rotcli.ops.scene.pivot import pivot_point

COUNT_KEYS = ("vertices", "faces", "meshes", "instances", "nodes", "materials", "textures", "animations", "skins")
COMPRESSED_STATUS = "compressed (not decoded)"


def info_task(task):
    """Run :func:`file_info` for one ``(path, fmt)`` task of a batch (:mod:`rotcli.ops.run.batch`).

    Top-level so that process pools and remote executors can pickle it.

    Returns
    -------
    rotcli.ops.run.batch.Outcome
        ``value`` is the :func:`file_info` dict; ``error`` the library error
        of an unreadable input.
    """
    from rotcli.ops.run.batch import capture

    path, fmt = task
    return capture(file_info, path, fmt)


def file_info(path: str, fmt: str | None = None) -> dict[str, Any]:
    """Describe a mesh file.

    Parameters
    ----------
    path : str or os.PathLike
    fmt : str, optional
        Format name overriding the extension.

    Returns
    -------
    dict
        See the module docstring; ``json.dumps`` works on it as is.

    Raises
    ------
    InputError
        Missing, unreadable, malformed or unsupported input.
    """
    loaded = mesh_io.load(path, fmt, welded=True)
    counts = dict.fromkeys(COUNT_KEYS, 0)
    positions = mesh_io.all_positions(loaded.meshes)  # finite: load refuses others
    # The meshes' analyses and the centroid's sort of the distinct points are independent.
    rows, centroid = side_by_side(
        lambda: _compressed_rows(loaded) if loaded.compressed else [_mesh_row(mesh) for mesh in loaded.meshes],
        lambda: pivot_point("centroid", positions) if len(positions) else None,
        work=len(positions),
    )
    geometry = "decoded"
    if loaded.compressed:
        geometry = "compressed (not decoded): " + ", ".join(loaded.compressed)
        if loaded.undecoded:
            geometry += f" ({loaded.undecoded[0]})"
    counts["vertices"] = sum(row["vertices"] for row in rows)
    counts["faces"] = sum(row["faces"] for row in rows)
    counts["instances"] = counts["meshes"] = len(rows)
    if loaded.gltf is not None:
        for key in ("meshes", "nodes", "materials", "textures", "animations", "skins"):
            counts[key] = len(loaded.gltf.get(key, []))
    elif loaded.format == "obj":
        counts["materials"], counts["textures"] = _obj_materials(loaded)
    bounds = None
    if len(positions):
        lo, hi = column_bounds(positions)
        bounds = {
            "min": _floats(lo),
            "max": _floats(hi),
            "center": _floats(pivot_point("center", positions)),
            "centroid": _floats(centroid),
        }
    return {
        "file": loaded.name,
        "format": loaded.format,
        "encoding": loaded.encoding,
        "geometry": geometry,
        "counts": counts,
        "bounds": bounds,
        "meshes": rows,
    }


def _mesh_row(mesh):
    mesh.weld_faces()
    result = analyse(mesh.vertices, mesh.faces, welded=mesh.welded)
    return {
        "name": mesh.name,
        "node": mesh.node,
        "vertices": mesh.vertex_count,
        "faces": len(mesh.faces),
        "closed": bool(result["closed"]),
        "volume": _float(result["volume"]),
        "signed_volume": _float(result["signed_volume"]),
        "area": _float(result["area"]),
        "genus": result["genus"],
        "components": int(result["components"]),
        "status": result["status"],
        "topology": result["topology"],
    }


def _compressed_rows(loaded):
    document = loaded.gltf
    rows = []
    try:
        for node_index, mesh_index, _ in gltf_scene.gltf_instances(document):
            vertices, faces = gltf_scene.gltf_mesh_counts(document, mesh_index)
            node = document["nodes"][node_index]
            rows.append(
                {
                    "name": str(document["meshes"][mesh_index].get("name", mesh_index)),
                    "node": str(node.get("name", node_index)),
                    "vertices": int(vertices),
                    "faces": int(faces),
                    "closed": None,
                    "volume": None,
                    "signed_volume": None,
                    "area": None,
                    "genus": None,
                    "components": None,
                    "status": COMPRESSED_STATUS,
                    "topology": None,
                }
            )
    except (KeyError, IndexError, TypeError, ValueError) as exc:
        raise InputError(f"{loaded.name}: malformed glTF: bad node, mesh or accessor reference ({exc!r})") from None
    return rows


def _obj_materials(loaded):
    # Materials defined in the .mtl files the OBJ names (missing ones count nothing).
    base = Path(loaded.name).parent
    names, textures = set(), set()
    for match in re.finditer(rb"^[ \t]*mtllib[ \t]+([^\r\n#]+)", loaded.data, re.M):
        mtl = base / match.group(1).decode("utf-8", "replace").strip()
        try:
            text = mtl.read_text(encoding="utf-8", errors="replace")
        except OSError:
            continue
        for line in text.splitlines():
            parts = line.split(None, 1)
            if len(parts) == 2 and parts[0] == "newmtl":
                names.add(parts[1].strip())
            elif len(parts) == 2 and parts[0].lower().startswith(("map_", "bump", "disp", "decal", "norm")):
                textures.add(parts[1].split()[-1])
    return len(names), len(textures)


def _float(value):
    if value is None:
        return None
    value = float(value)
    return value if math.isfinite(value) else None


def _floats(values):
    return [_float(v) for v in np.asarray(values, dtype=np.float64)]
