"""Linear-blend skinning of glTF primitives: where a skinned mesh is actually drawn.

A skinned mesh node's own world transform is ignored (glTF 2.0 §3.7.3.3):
vertex ``v`` with joints ``j_k`` and weights ``w_k`` is drawn at
``sum_k w_k · world[joints[j_k]] · inverseBindMatrices[j_k] · v``. Readers
that place skinned meshes by their node transform see a pose no viewer shows
(and a rotation applied through the joints not at all).
"""

import numpy as np

from rotcli.formats.gltf_accessors import check_type, read_accessor


def joint_matrices(doc, world, skin_index):
    """``world[joint] @ inverseBindMatrix`` of every joint of a skin, ndarray (J, 4, 4) float64."""
    skin = doc.items("skins")[skin_index]
    joints = list(skin.get("joints", []))
    if "inverseBindMatrices" in skin:
        where = f"skins[{skin_index}].inverseBindMatrices"
        check_type(doc, skin["inverseBindMatrices"], "MAT4", where)
        inverse = read_accessor(doc, skin["inverseBindMatrices"]).reshape(-1, 4, 4).transpose(0, 2, 1)
        if len(inverse) < len(joints):
            raise doc.error(where, f"{len(inverse)} matrices for {len(joints)} joints")
    else:
        inverse = np.broadcast_to(np.eye(4), (len(joints), 4, 4))
    return np.stack([world[j] @ inverse[k] for k, j in enumerate(joints)]) if joints else np.zeros((0, 4, 4))


def blend_matrices(doc, world, node_index, prim, where):
    """The per-vertex skinning matrices of one primitive of a skinned mesh node.

    Parameters
    ----------
    doc : rotcli.formats.gltf_document.Document
    world : sequence of ndarray (4, 4)
        World matrices of every node.
    node_index : int
        The node with ``skin`` and ``mesh``.
    prim : dict
        One primitive of its mesh.
    where : str
        The primitive's JSON path, for messages.

    Returns
    -------
    ndarray, shape (n, 4, 4), float64, or None
        ``sum_k w_k · jointMatrix[j_k]`` per vertex; ``None`` when the
        primitive has no JOINTS_0/WEIGHTS_0 (then it is not skinned).

    Raises
    ------
    InputError
        Joint indices outside the skin, or JOINTS/WEIGHTS counts unlike POSITION's.
    """
    attributes = prim.get("attributes") or {}
    if "JOINTS_0" not in attributes or "WEIGHTS_0" not in attributes:
        return None
    matrices = joint_matrices(doc, world, doc.items("nodes")[node_index]["skin"])
    count = doc.items("accessors")[attributes["POSITION"]]["count"]
    out = np.zeros((count, 4, 4))
    k = 0
    while f"JOINTS_{k}" in attributes and f"WEIGHTS_{k}" in attributes:
        joints = read_accessor(doc, attributes[f"JOINTS_{k}"])
        weights = read_accessor(doc, attributes[f"WEIGHTS_{k}"])
        if len(joints) != count or len(weights) != count or joints.shape[1] != weights.shape[1]:
            raise doc.error(f"{where}.attributes.JOINTS_{k}", "JOINTS/WEIGHTS do not match POSITION's count")
        used = weights != 0
        if used.any() and (joints[used].max() >= len(matrices) or joints[used].min() < 0):
            raise doc.error(
                f"{where}.attributes.JOINTS_{k}", f"a joint index outside the skin's {len(matrices)} joints"
            )
        picked = matrices[np.where(used, joints, 0).astype(np.int64)]
        out += np.einsum("nc,ncij->nij", weights, picked)
        k += 1
    return out


def skin_points(blend, positions):
    """``blend @ [p, 1]`` for every vertex: ndarray (n, 3) float64."""
    return np.einsum("nij,nj->ni", blend[:, :3, :3], positions) + blend[:, :3, 3]
