"""Build ``mmocap/data/body_hm08.npz`` from the MakeHuman HM08 base mesh and its CMU-MB rig.

Usage::

    python scripts/build_body_asset.py --makehuman DIR [--out mmocap/data/body_hm08.npz]

``DIR`` holds MakeHuman's ``base.obj``, ``basemesh_vertex_groups.json``, ``rig.cmu_mb.json`` and
``weights.cmu_mb.json`` (the HM08 data MPFB2 ships, CC0); trimesh reads the OBJ.

The asset holds the skin only (the ``body`` group, vertices 0..13379; helper geometry and the
joint cubes are dropped), in the project's world frame: metres, Z up, facing -Y, feet on z = 0.
Quads are split along their shorter diagonal. The 31 CMU-MB bones are summed onto the paper's
16 joints and each vertex keeps its 4 largest joint weights, renormalised. Bone heads and tails
are recomputed from this mesh (the mean of a joint cube's vertices, or of the listed vertices)
because the rig's ``default_position`` values belong to another body shape: they sit up to
~5 cm away from this mesh's cubes, e.g. outside the forearm at the wrist.

Arrays written (``np.savez_compressed``):

- ``vertices`` (V, 3) float32, ``faces`` (T, 3) int32 (counter-clockwise seen from outside),
- ``weight_joint`` (V, 4) uint8 and ``weight_value`` (V, 4) float32 (rows sum to 1),
- ``joint_names`` (16,) str and ``joint_pivots`` (16, 3) float64,
- ``landmark_names`` (L,) str and ``landmark_points`` (L, 3) float64,
- ``credit`` () str, ``format_version`` () int64.
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from pathlib import Path

import numpy as np
import trimesh
from trimesh.exchange.obj import load_obj

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from mmocap.atomic import atomic_path  # noqa: E402
from mmocap.skeleton import JOINTS  # noqa: E402

FORMAT_VERSION = 1
SKIN_VERTICES = 13380  # HM08: vertices 0..13379 are the skin, the rest helpers and joint cubes
CREDIT = "Derived from the MakeHuman HM08 base mesh and CMU-MB rig (CC0 1.0), via MPFB2"

BONE_TO_JOINT = {
    "Hips": "Root",
    "LowerBack": "BottomSpine",
    "Spine": "UpperSpine", "Spine1": "UpperSpine",
    "Neck": "Neck", "Neck1": "Neck", "Head": "Neck",
    "LeftShoulder": "LShoulder", "LeftArm": "LShoulder", "LeftForeArm": "LElbow",
    "LeftHand": "LWrist", "LThumb": "LWrist", "LeftFingerBase": "LWrist", "LeftHandFinger1": "LWrist",
    "RightShoulder": "RShoulder", "RightArm": "RShoulder", "RightForeArm": "RElbow",
    "RightHand": "RWrist", "RThumb": "RWrist", "RightFingerBase": "RWrist", "RightHandFinger1": "RWrist",
    "LHipJoint": "LHip", "LeftUpLeg": "LHip", "LeftLeg": "LKnee", "LeftFoot": "LAnkle", "LeftToeBase": "LAnkle",
    "RHipJoint": "RHip", "RightUpLeg": "RHip", "RightLeg": "RKnee", "RightFoot": "RAnkle", "RightToeBase": "RAnkle",
}

# Each joint pivots at the head of one bone.
JOINT_PIVOT_BONE = {
    "Root": "Hips", "BottomSpine": "LowerBack", "UpperSpine": "Spine", "Neck": "Neck",
    "LShoulder": "LeftArm", "LElbow": "LeftForeArm", "LWrist": "LeftHand",
    "RShoulder": "RightArm", "RElbow": "RightForeArm", "RWrist": "RightHand",
    "LHip": "LeftUpLeg", "LKnee": "LeftLeg", "LAnkle": "LeftFoot",
    "RHip": "RightUpLeg", "RKnee": "RightLeg", "RAnkle": "RightFoot",
}


def to_world(points_mh: np.ndarray) -> np.ndarray:
    """MakeHuman (decimetres, Y up, facing +Z) -> project frame (metres, Z up, facing -Y)."""
    x, y, z = points_mh[..., 0], points_mh[..., 1], points_mh[..., 2]
    return 0.1 * np.stack([x, -z, y], axis=-1)


def read_obj(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """All vertices ``(19158, 3)`` in MakeHuman units and file order, and the ``body`` group's quads ``(Q, 4)``.

    trimesh triangulates the faces of the mesh it builds, so the quads come from its OBJ parser,
    which keeps each group's faces as written (0-based indices into the file's vertex list).
    """
    with warnings.catch_warnings():
        # trimesh turns the OBJ's texture coordinates into a texture visual and warns about the
        # vertices without one; the asset does not use them.
        warnings.simplefilter("ignore", RuntimeWarning)
        vertices = trimesh.load(path, process=False, maintain_order=True, skip_materials=True).vertices
        with open(path, encoding="utf-8") as file:
            groups = load_obj(file, group_material=False, skip_materials=True, maintain_order=True, split_groups=True)
    return np.asarray(vertices, dtype=np.float64), np.asarray(groups["geometry"]["body"]["faces"])


def triangulate(quads: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """Split quads ``(Q, 4)`` into triangles ``(2Q, 3)`` along the shorter diagonal, keeping the winding.

    By hand because trimesh (``trimesh.geometry.triangulate_quads``) always splits along the
    first diagonal; HM08's quads are not planar, and the shorter diagonal follows the skin better.
    """
    a, b, c, d = (quads[:, k] for k in range(4))
    split_ac = np.linalg.norm(vertices[a] - vertices[c], axis=1) <= np.linalg.norm(vertices[b] - vertices[d], axis=1)
    first = np.where(split_ac[:, None], np.stack([a, b, c], 1), np.stack([a, b, d], 1))
    second = np.where(split_ac[:, None], np.stack([a, c, d], 1), np.stack([b, c, d], 1))
    return np.concatenate([first, second]).astype(np.int32)


def vertex_ranges(groups: dict, name: str) -> np.ndarray:
    """Vertex indices of a group of ``basemesh_vertex_groups.json`` (inclusive ranges)."""
    return np.concatenate([np.arange(lo, hi + 1) for lo, hi in groups[name]])


def bone_end(end: dict, world: np.ndarray, groups: dict) -> np.ndarray:
    """Position of a bone head or tail recomputed from the mesh by the rig's own strategy."""
    if end["strategy"] == "CUBE":
        return world[vertex_ranges(groups, end["cube_name"])].mean(axis=0)
    if end["strategy"] == "MEAN":
        return world[end["vertex_indices"]].mean(axis=0)
    raise SystemExit(f"unsupported bone end strategy {end['strategy']!r}")


def joint_weights(weights: dict[str, list], n_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """CMU-MB bone weights summed per joint, top 4 kept and renormalised: ``(V, 4)`` joints, values."""
    unknown = sorted(set(weights) - set(BONE_TO_JOINT))
    if unknown:
        raise SystemExit(f"weights name bones with no joint mapping: {unknown}")
    dense = np.zeros((n_vertices, len(JOINTS)))
    for bone, pairs in weights.items():
        pairs = np.asarray(pairs, dtype=np.float64)
        index = pairs[:, 0].astype(np.int64)
        skin = index < n_vertices
        np.add.at(dense[:, JOINTS.index(BONE_TO_JOINT[bone])], index[skin], pairs[skin, 1])
    top = np.argsort(-dense, axis=1, kind="stable")[:, :4]
    value = np.take_along_axis(dense, top, axis=1)
    if np.any(value[:, 0] <= 0):
        raise SystemExit("some skin vertices carry no skinning weight")
    value /= value.sum(axis=1, keepdims=True)
    return top.astype(np.uint8), value.astype(np.float32)


def build(makehuman: Path) -> dict[str, np.ndarray]:
    """The asset's arrays, from the MakeHuman files in ``makehuman``."""
    all_vertices, quads = read_obj(makehuman / "base.obj")
    world = to_world(all_vertices)
    groups = json.loads((makehuman / "basemesh_vertex_groups.json").read_text(encoding="utf-8"))
    rig = json.loads((makehuman / "rig.cmu_mb.json").read_text(encoding="utf-8"))
    weights = json.loads((makehuman / "weights.cmu_mb.json").read_text(encoding="utf-8"))["weights"]

    quads = quads[np.all(quads < SKIN_VERTICES, axis=1)]
    skin = world[:SKIN_VERTICES]
    faces = triangulate(quads, skin)
    # trimesh's volume is signed: negative when the faces wind clockwise seen from outside.
    if trimesh.Trimesh(skin, faces, process=False).volume < 0:
        faces = faces[:, ::-1].copy()

    heads = {bone: bone_end(spec["head"], world, groups) for bone, spec in rig.items()}
    tails = {bone: bone_end(spec["tail"], world, groups) for bone, spec in rig.items()}
    shift = max(
        np.abs(heads[b] - rig[b]["head"]["default_position"]).max() for b in rig
    )
    print(f"bone heads recomputed from the mesh differ from the rig's default_position by up to {shift * 100:.1f} cm")

    floor = np.array([0.0, 0.0, skin[:, 2].min()])
    pivots = np.array([heads[JOINT_PIVOT_BONE[joint]] for joint in JOINTS]) - floor
    landmarks = {
        "head_centre": 0.5 * (heads["Head"] + tails["Head"]),
        "thorax": heads["Neck"],
        # Hand axis for the wrist frames: the middle finger's knuckle.
        "lknuckle": world[vertex_ranges(groups, "joint-l-finger-3-1")].mean(axis=0),
        "rknuckle": world[vertex_ranges(groups, "joint-r-finger-3-1")].mean(axis=0),
    }
    weight_joint, weight_value = joint_weights(weights, SKIN_VERTICES)
    vertices = (skin - floor).astype(np.float32)
    print(f"{len(vertices)} vertices, {len(faces)} triangles, height {vertices[:, 2].max():.4f} m")
    return {
        "vertices": vertices,
        "faces": faces,
        "weight_joint": weight_joint,
        "weight_value": weight_value,
        "joint_names": np.array(JOINTS),
        "joint_pivots": pivots,
        "landmark_names": np.array(list(landmarks)),
        "landmark_points": np.array(list(landmarks.values())) - floor,
        "credit": np.array(CREDIT),
        "format_version": np.array(FORMAT_VERSION),
    }


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--makehuman", type=Path, required=True, help="folder with base.obj and the group, rig, weight JSON")
    parser.add_argument("--out", type=Path, default=REPO / "mmocap" / "data" / "body_hm08.npz")
    args = parser.parse_args(argv)
    arrays = build(args.makehuman)
    with atomic_path(args.out) as tmp:
        np.savez_compressed(tmp, **arrays)
    print(f"wrote {args.out} ({args.out.stat().st_size / 1e6:.2f} MB)")


if __name__ == "__main__":
    main()
