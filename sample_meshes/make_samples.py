"""Write the project's own sample meshes: an L-shaped bracket whose orientation is obvious.

The bracket is the L polygon (0,0) (3,0) (3,0.5) (0.5,0.5) (0.5,2) (0,2)
extruded from z = 0 to z = 1: a long foot along +x, an upright along +y.
Every face is flat (its own vertices and normal), so renders show crisp edges.

Usage: ``python sample_meshes/make_samples.py`` (numpy only). The files are
written byte-for-byte deterministically.
"""

import json
import struct
import zlib
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
OUTLINE = np.array([(0, 0), (3, 0), (3, 0.5), (0.5, 0.5), (0.5, 2), (0, 2)], dtype=np.float64)


def faces():
    """Planar faces of the bracket as lists of 3-D corners, counter-clockwise seen from outside."""
    bottom = [(x, y, 0.0) for x, y in OUTLINE]
    top = [(x, y, 1.0) for x, y in OUTLINE]
    result = []
    for i in (1, 2, 3, 4):  # fan from corner 0 (the outline is star-shaped from there)
        result.append([top[0], top[i], top[i + 1]])
        result.append([bottom[0], bottom[i + 1], bottom[i]])
    for i in range(6):
        j = (i + 1) % 6
        result.append([bottom[i], bottom[j], top[j]])
        result.append([bottom[i], top[j], top[i]])
    return np.array(result, dtype=np.float64)  # (20, 3, 3)


def normals(tris):
    n = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def uvs(tris):
    """Texture coordinates from the dominant-axis projection, scaled into [0, 1]."""
    axis = np.abs(normals(tris)).argmax(axis=1)
    keep = np.array([[1, 2], [0, 2], [0, 1]])[axis]
    uv = np.take_along_axis(tris, keep[:, None, :].repeat(3, axis=1), axis=2)
    return uv / 3.0


def number(value):
    text = repr(float(value) + 0.0)
    return text[:-2] if text.endswith(".0") else text


def write_stl(tris, n):
    records = np.zeros(len(tris), dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])
    records["n"], records["v"] = n, tris
    header = b"rotcli sample: L bracket 3x2x1".ljust(80, b" ")
    (HERE / "bracket.stl").write_bytes(header + struct.pack("<I", len(tris)) + records.tobytes())
    lines = ["solid bracket"]
    for t, m in zip(tris, n, strict=True):
        lines.append(f"  facet normal {' '.join(number(v) for v in m)}")
        lines.append("    outer loop")
        lines.extend(f"      vertex {' '.join(number(v) for v in p)}" for p in t)
        lines.append("    endloop")
        lines.append("  endfacet")
    lines.append("endsolid bracket")
    (HERE / "bracket_ascii.stl").write_bytes(("\n".join(lines) + "\n").encode())


def write_obj(tris, n, uv):
    corners, index = np.unique(tris.reshape(-1, 3), axis=0, return_inverse=True)
    index = index.reshape(-1, 3) + 1
    lines = ["# rotcli sample: L bracket 3x2x1 (foot along +x, upright along +y)", "mtllib bracket.mtl", "o bracket"]
    lines += [f"v {' '.join(number(c) for c in p)}" for p in corners]
    lines += [f"vt {number(a)} {number(b)}" for a, b in uv.reshape(-1, 2)]
    lines += [f"vn {' '.join(number(c) for c in m)}" for m in n]
    lines.append("usemtl checker")
    for f, vi in enumerate(index):
        lines.append("f " + " ".join(f"{vi[k]}/{3 * f + k + 1}/{f + 1}" for k in range(3)))
    (HERE / "bracket.obj").write_bytes(("\n".join(lines) + "\n").encode())
    (HERE / "bracket.mtl").write_bytes(
        b"# rotcli sample material\nnewmtl checker\nKd 1 1 1\nmap_Kd textures/checker.png\n"
    )


def checker_png():
    """A 16x16 two-colour checker as PNG bytes (zlib only)."""
    cells = (np.indices((16, 16)).sum(axis=0) // 4) % 2
    rgb = np.where(cells[..., None] == 1, [230, 120, 30], [40, 90, 200]).astype(np.uint8)
    raw = b"".join(b"\x00" + row.tobytes() for row in rgb)

    def chunk(kind, data):
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", struct.pack(">IIBBBBB", 16, 16, 8, 2, 0, 0, 0))
        + chunk(b"IDAT", zlib.compress(raw, 9))
        + chunk(b"IEND", b"")
    )


def gltf_document(tris, n, uv, textured):
    positions = tris.reshape(-1, 3).astype("<f4")
    normal = np.repeat(n, 3, axis=0).astype("<f4")
    texcoord = uv.reshape(-1, 2).astype("<f4")
    blobs = [positions.tobytes(), normal.tobytes(), texcoord.tobytes()]
    views, offset = [], 0
    for blob in blobs:
        views.append({"buffer": 0, "byteOffset": offset, "byteLength": len(blob), "target": 34962})
        offset += len(blob)
    count = len(positions)
    doc = {
        "asset": {"version": "2.0", "generator": "rotcli sample_meshes/make_samples.py"},
        "scene": 0,
        "scenes": [{"name": "bracket", "nodes": [0]}],
        "nodes": [{"name": "stand", "translation": [0, 0, 0.5], "children": [1]}, {"name": "bracket", "mesh": 0}],
        "meshes": [
            {
                "name": "bracket",
                "primitives": [{"attributes": {"POSITION": 0, "NORMAL": 1, "TEXCOORD_0": 2}, "material": 0}],
            }
        ],
        "materials": [
            {
                "name": "checker",
                "pbrMetallicRoughness": {
                    "baseColorFactor": [0.9, 0.5, 0.2, 1],
                    "metallicFactor": 0,
                    "roughnessFactor": 0.8,
                },
            }
        ],
        "accessors": [
            {
                "bufferView": 0,
                "componentType": 5126,
                "count": count,
                "type": "VEC3",
                "min": positions.min(axis=0).tolist(),
                "max": positions.max(axis=0).tolist(),
            },
            {"bufferView": 1, "componentType": 5126, "count": count, "type": "VEC3"},
            {"bufferView": 2, "componentType": 5126, "count": count, "type": "VEC2"},
        ],
        "bufferViews": views,
        "buffers": [{"byteLength": offset}],
    }
    if textured:
        doc["materials"][0]["pbrMetallicRoughness"] = {
            "baseColorTexture": {"index": 0},
            "metallicFactor": 0,
            "roughnessFactor": 0.8,
        }
        doc["textures"] = [{"source": 0}]
        doc["images"] = [{"uri": "textures/checker.png"}]
    return doc, b"".join(blobs)


def write_gltf(tris, n, uv):
    doc, blob = gltf_document(tris, n, uv, textured=True)
    doc["buffers"][0]["uri"] = "bracket.bin"
    (HERE / "bracket.bin").write_bytes(blob)
    (HERE / "bracket.gltf").write_bytes((json.dumps(doc, indent=2) + "\n").encode())
    doc, blob = gltf_document(tris, n, uv, textured=False)
    text = json.dumps(doc, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 4)
    blob += b"\x00" * (-len(blob) % 4)
    chunks = struct.pack("<I4s", len(text), b"JSON") + text + struct.pack("<I4s", len(blob), b"BIN\x00") + blob
    (HERE / "bracket.glb").write_bytes(struct.pack("<4sII", b"glTF", 2, 12 + len(chunks)) + chunks)


def write_zup_stl(tris, n):
    """``bracket_zup.stl``: the same bracket as a Z-up tool exports it (upright along +z, foot along +x).

    The README's headline picture turns it with ``zup-to-yup``; it is ``x:90``
    applied to the Y-up bracket, (x, y, z) -> (x, -z, y), exact in float32.
    """

    def turn(a):
        return np.stack([a[..., 0], -a[..., 2], a[..., 1]], axis=-1) + 0.0

    records = np.zeros(len(tris), dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])
    records["n"], records["v"] = turn(n), turn(tris)
    header = b"rotcli sample: L bracket 3x2x1, Z-up".ljust(80, b" ")
    (HERE / "bracket_zup.stl").write_bytes(header + struct.pack("<I", len(tris)) + records.tobytes())


def main():
    tris = faces()
    n = normals(tris)
    uv = uvs(tris)
    (HERE / "textures").mkdir(exist_ok=True)
    (HERE / "textures" / "checker.png").write_bytes(checker_png())
    write_stl(tris, n)
    write_zup_stl(tris, n)
    write_obj(tris, n, uv)
    write_gltf(tris, n, uv)


if __name__ == "__main__":
    main()
