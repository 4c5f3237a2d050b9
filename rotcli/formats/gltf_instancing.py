"""``EXT_mesh_gpu_instancing``: one mesh node drawn once per instance.

The extension gives a node per-instance TRANSLATION / ROTATION / SCALE
accessors (any subset, equal counts); instance ``k`` is drawn with the world
matrix ``world[node] · T_k · R_k · S_k``.
"""

import numpy as np

from rotcli.core.quaternion import matrix_from_quaternion, quaternion_from_matrix, xyzw
from rotcli.formats.gltf_accessors import check_type, read_accessor

EXTENSION = "EXT_mesh_gpu_instancing"
_TYPES = {"TRANSLATION": "VEC3", "ROTATION": "VEC4", "SCALE": "VEC3"}


def instance_attributes(node):
    """The node's ``EXT_mesh_gpu_instancing.attributes`` dict, or None when it has no instances."""
    ext = (node.get("extensions") or {}).get(EXTENSION)
    if not isinstance(ext, dict):
        return None
    attributes = ext.get("attributes")
    return attributes if isinstance(attributes, dict) and attributes else None


def instance_matrices(doc, node_index):
    """The local matrices ``T_k · R_k · S_k`` of a node's instances.

    Parameters
    ----------
    doc : rotcli.formats.gltf_document.Document
    node_index : int

    Returns
    -------
    ndarray, shape (k, 4, 4), float64, or None
        None when the node does not use the extension.

    Raises
    ------
    InputError
        Accessors of the wrong type or of different counts.
    """
    attributes = instance_attributes(doc.items("nodes")[node_index])
    if attributes is None:
        return None
    where = f"nodes[{node_index}].extensions.{EXTENSION}.attributes"
    values, count = {}, None
    for name, kind in _TYPES.items():
        if name not in attributes:
            continue
        check_type(doc, attributes[name], kind, f"{where}.{name}")
        values[name] = read_accessor(doc, attributes[name])
        if count is not None and len(values[name]) != count:
            raise doc.error(f"{where}.{name}", f"{len(values[name])} instances, the other attributes have {count}")
        count = len(values[name])
    if count is None:
        return None
    out = np.broadcast_to(np.eye(4), (count, 4, 4)).copy()
    if "ROTATION" in values:
        for k, (x, y, z, w) in enumerate(values["ROTATION"]):
            out[k, :3, :3] = matrix_from_quaternion((w, x, y, z))[:3, :3]
    if "SCALE" in values:
        out[:, :3, :3] *= values["SCALE"][:, None, :]
    if "TRANSLATION" in values:
        out[:, :3, 3] = values["TRANSLATION"]
    return out


def turned_instances(doc, n, local, hint):
    """The TRS of ``local · I_k`` for each instance ``I_k`` of node ``n``: (translations, xyzw rotations, scales).

    ``local`` (shape (4, 4)) is the node's mesh-space bake; ``hint`` ends each error message.

    Raises
    ------
    InputError
        An instance whose turned transform is no translation·rotation·scale
        (a shear, from a node world matrix that scales unevenly).
    """
    where = f"nodes[{n}].extensions.{EXTENSION}"
    turned = local @ instance_matrices(doc, n)
    linear = turned[:, :3, :3]
    scales = np.linalg.norm(linear, axis=1)  # column norms
    flip = np.linalg.det(linear) < 0
    scales[flip, 0] *= -1  # a mirror is a negative scale
    if not np.all(np.abs(scales) > 0):
        raise doc.error(where, f"an instance has a zero scale; cannot bake; {hint}")
    rotations = linear / scales[:, None, :]
    gram = np.einsum("kji,kjl->kil", rotations, rotations)
    bad = np.flatnonzero(np.abs(gram - np.eye(3)).max(axis=(1, 2)) > 1e-9)
    if len(bad):
        raise doc.error(
            where,
            f"instance {bad[0]} rotated is sheared (its node's world transform scales unevenly), "
            f"which an instance's translation/rotation/scale cannot hold; {hint}",
        )
    quaternions = np.array([xyzw(quaternion_from_matrix(r)) for r in rotations])
    return turned[:, :3, 3], quaternions, scales


def instance_buffer(doc, attributes):
    """The buffer of a node's instance accessors (new ones go beside them)."""
    for a in attributes.values():
        view = doc.items("accessors")[a].get("bufferView")
        if view is not None:
            return doc.items("bufferViews")[view]["buffer"]
    return None
