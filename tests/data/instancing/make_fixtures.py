"""Make the EXT_mesh_gpu_instancing fixtures of tests/test_gltf_instancing.py (issue 20 item 3).

    python tests/data/instancing/make_fixtures.py CORPUS/gltf/Box-glb/Box.glb tests/data/instancing
    npx @gltf-transform/cli@4.5.1 instance tests/data/instancing/boxes7.glb tests/data/instancing/boxes7_instanced.glb

boxes7.glb: Box.glb's root node (a matrix turning x:-90) with seven children drawing Box's mesh, each
with its own translation, rotation and scale (one scale non-uniform). glTF-Transform's ``instance``
turns the seven nodes into one node with EXT_mesh_gpu_instancing (TRANSLATION/ROTATION/SCALE).
"""

import json
import math
import struct
import sys
from pathlib import Path


def _glb(doc, binary):
    text = json.dumps(doc, separators=(",", ":")).encode()
    text += b" " * (-len(text) % 4)
    binary += b"\\0" * (-len(binary) % 4)
    total = 12 + 8 + len(text) + 8 + len(binary)
    return (
        struct.pack("<III", 0x46546C67, 2, total)
        + struct.pack("<II", len(text), 0x4E4F534A)
        + text
        + struct.pack("<II", len(binary), 0x004E4942)
        + binary
    )


def main(box, folder):
    data = Path(box).read_bytes()
    length = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20 : 20 + length])
    binary = data[28 + length :]
    del doc["nodes"][1:]  # Box's mesh node: the seven below replace it
    children = []
    for k in range(7):
        angle = math.radians(25 * k)
        axis = [(k % 3 == 0) * 1.0, (k % 3 == 1) * 1.0, (k % 3 == 2) * 1.0]
        s = math.sin(angle / 2)
        node = {
            "name": f"box{k}",
            "mesh": 0,
            "translation": [1.5 * k - 4.5, 0.25 * k, (-1) ** k * 0.75],
            "rotation": [axis[0] * s, axis[1] * s, axis[2] * s, math.cos(angle / 2)],
            "scale": [0.5 + 0.1 * k] * 3 if k != 5 else [1.0, 0.5, 2.0],
        }
        children.append(len(doc["nodes"]))
        doc["nodes"].append(node)
    doc["nodes"][0]["children"] = children
    Path(folder, "boxes7.glb").write_bytes(_glb(doc, binary))


if __name__ == "__main__":
    main(*sys.argv[1:3])
