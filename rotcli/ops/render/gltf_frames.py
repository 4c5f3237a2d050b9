"""Which of trimesh's frames of a glTF scene are skinned or GPU-instanced, for drawing them where viewers do.

trimesh places a skinned mesh by its node's transform (glTF says the joints
pose it) and draws an ``EXT_mesh_gpu_instancing`` node once; the readers of
:mod:`rotcli.formats.gltf` know both, by glTF node index. This module maps
trimesh's frame names back to those nodes.
"""

import numpy as np

from rotcli.ops.scene.meshes import read_gltf_json


def gltf_skinned_frames(scene, source):
    """The per-vertex skinning matrices of trimesh's frames that draw a skinned glTF primitive.

    trimesh places a skinned mesh by its node's transform, which glTF says
    is ignored (the joints pose it): these matrices
    (:func:`rotcli.formats.gltf.skinned_primitives`) put it where viewers draw it.

    Parameters
    ----------
    scene : trimesh.Scene
        ``source`` as ``trimesh.load_scene`` read it.
    source : rotcli.formats.Source
        A glTF/GLB file.

    Returns
    -------
    dict of str to ndarray (n, 4, 4) float64
        Frame name (of ``scene.graph.nodes_geometry``) -> one matrix per vertex of its geometry.
    """
    from rotcli.formats.gltf import skinned_primitives

    if not read_gltf_json(source.data, source.name, source.format).get("skins"):
        return {}
    skinned = skinned_primitives(source)
    if not skinned:
        return {}
    out = {}
    for frame, n in _frame_nodes(scene, source).items():
        if n not in skinned:
            continue
        # The primitive is found by its positions (trimesh keeps them as stored).
        vertices = np.asarray(scene.geometry[scene.graph[frame][1]].vertices, dtype=np.float64)
        for _, positions, blend in skinned[n]:
            if positions.shape == vertices.shape and np.array_equal(positions, vertices):
                out[frame] = blend
                break
    return out


def gltf_instanced_frames(scene, source):
    """The ``EXT_mesh_gpu_instancing`` instances of trimesh's frames (trimesh draws each node once).

    Parameters
    ----------
    scene : trimesh.Scene
        ``source`` as ``trimesh.load_scene`` read it.
    source : rotcli.formats.Source
        A glTF/GLB file.

    Returns
    -------
    dict of str to ndarray (k, 4, 4) float64
        Frame name -> the local matrices of its node's instances: instance
        ``i`` is drawn with ``frame transform @ matrices[i]``.
    """
    from rotcli.formats.gltf import node_instances
    from rotcli.formats.gltf_instancing import EXTENSION

    used = read_gltf_json(source.data, source.name, source.format).get("extensionsUsed")
    if not isinstance(used, list) or EXTENSION not in used:
        return {}
    instanced = node_instances(source)
    if not instanced:
        return {}
    return {frame: instanced[n] for frame, n in _frame_nodes(scene, source).items() if n in instanced}


def _frame_nodes(scene, source):
    """Geometry frame of ``scene.graph.nodes_geometry`` -> the glTF node index that placed it."""
    from trimesh.util import unique_name

    # trimesh names a node's frame as below (its glTF loader); a node with several primitives gets
    # one child frame per primitive.
    index: dict[str, int] = {}
    counts: dict[str | None, int] = {}
    for i, node in enumerate(read_gltf_json(source.data, source.name, source.format).get("nodes", [])):
        index[unique_name(node.get("name", str(i)), index, counts=counts)] = i
    parents = scene.graph.transforms.parents
    out = {}
    for frame in scene.graph.nodes_geometry:
        n = index.get(frame, index.get(parents.get(frame)))
        if n is not None:
            out[frame] = n
    return out
