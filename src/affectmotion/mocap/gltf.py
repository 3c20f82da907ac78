"""glTF 2.0 export of a rotation motion: a skinned skeleton and one animation, as ``.glb``
(binary) or ``.gltf`` (JSON with its buffer embedded as a base64 data URI, so one self-contained
file either way), written with ``pygltflib``; the format web viewers, Blender, Unity, Unreal and
Godot import. The project reads BVH and position CSV; it does not read glTF back.

What a file holds (:func:`write_gltf`):

- the motion in the standard BVH layout (:mod:`affectmotion.mocap.convention`: translation on
  the root only, the root on the ground under the hips), as ``generate`` writes BVH, so every
  joint sits where our forward kinematics of that BVH puts it (``layout="source"`` keeps the
  source's channels: a joint with position channels then gets a translation channel);
- one node per joint in the skeleton's order (node ``j`` is joint ``j``), then one per End Site
  (``<joint>_end``), children as in the skeleton; each node's rest translation is its OFFSET,
  its rest rotation the identity (the BVH rest pose is the bind pose);
- lengths in metres, glTF's unit: file units times :data:`LENGTH_UNITS` of ``units`` (the
  Bandai BVH are in cm, so 0.01; MoDa's in inches, 0.0254); ``"auto"`` takes the unit that
  makes the rest pose's size an adult's (:func:`guess_units`). Y up and +Z forward as in the
  recordings and in glTF, so no axes change. ``asset.extras`` states ``source_units`` and
  ``metres_per_unit``;
- a skin over all those nodes (inverse bind matrices of the rest pose) and a mesh skinned to
  it so viewers show a figure: one octahedral bone (Blender's bone shape) from each joint to
  each child and End Site, its vertices bound wholly to the parent joint. A bare root-motion
  joint (one child, no End Site: Bandai's ``joint_Root`` on the ground) gets no bone drawn;
- one animation: per joint with rotation channels a rotation channel (unit quaternions
  ``x y z w``, sign-continuous, LINEAR, i.e. slerp), per joint with position channels (the
  root) a translation channel, keyframes at ``frame / fps`` seconds. A clip of no frames gets
  no animation.
"""

from __future__ import annotations

import base64
from pathlib import Path

import numpy as np
import pygltflib as gl

from affectmotion.atomic import atomic_write_bytes, atomic_write_text
from affectmotion.errors import ConfigError
from affectmotion.mocap.convention import apply_layout
from affectmotion.mocap.rotations import continuous_quaternions, euler_quaternions
from affectmotion.mocap.skeleton import Motion, Skeleton

SUFFIXES = (".glb", ".gltf")
#: metres per file unit
LENGTH_UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254}
TYPICAL_SIZE_M = 1.7  # an adult's height or arm span: the rest pose's largest extent
BONE_WIDTH = 0.1  # an octahedral bone's half-width, as a fraction of its length ...
MAX_BONE_WIDTH_M = 0.03  # ... up to this
_FLOAT, _UBYTE, _USHORT = gl.FLOAT, gl.UNSIGNED_BYTE, gl.UNSIGNED_SHORT


def rest_points(skeleton: Skeleton) -> np.ndarray:
    """``(J + E, 3)`` rest-pose world positions (file units) of the joints, then the End Sites:
    every OFFSET, no rotation (position channels play no part)."""
    pos = np.zeros((skeleton.n_joints, 3))
    for j, p in enumerate(skeleton.parents):
        pos[j] = skeleton.offsets[j] + (pos[p] if p >= 0 else 0.0)
    ends = pos[skeleton.end_parents] + skeleton.end_offsets
    return np.concatenate([pos, ends], axis=0)


def guess_units(skeleton: Skeleton) -> str:
    """The unit of :data:`LENGTH_UNITS` that makes the rest pose's largest extent (an adult's
    height or arm span) closest to :data:`TYPICAL_SIZE_M`: ``cm`` for Bandai, ``in`` for MoDa."""
    size = float(np.ptp(rest_points(skeleton), axis=0).max())
    if not np.isfinite(size) or size <= 0:
        return "m"
    return min(LENGTH_UNITS, key=lambda u: abs(np.log(size * LENGTH_UNITS[u] / TYPICAL_SIZE_M)))


def metres_per_unit(skeleton: Skeleton, units: str = "auto") -> tuple[str, float]:
    """``(unit, metres per file unit)`` for ``units`` (a key of :data:`LENGTH_UNITS` or
    ``"auto"``: :func:`guess_units`)."""
    unit = guess_units(skeleton) if units == "auto" else units
    if unit not in LENGTH_UNITS:
        raise ConfigError(f"unknown length unit {units!r}: use auto, {', '.join(LENGTH_UNITS)}")
    return unit, LENGTH_UNITS[unit]


def gltf_motion(motion: Motion, layout: str = "standard") -> Motion:
    """The motion as :func:`write_gltf` animates it (in file units): ``layout`` applied."""
    return apply_layout(motion, layout)


def write_gltf(
    path: str | Path, motion: Motion, units: str = "auto", layout: str = "standard"
) -> Path:
    """Write ``motion`` as glTF 2.0 at ``path`` (``.glb``: binary; ``.gltf``: JSON with the
    buffer embedded), atomically; see the module docstring. ``units``: the file's length unit
    (``"auto"``, or a key of :data:`LENGTH_UNITS`); ``layout``: ``"standard"`` or ``"source"``."""
    path = Path(path)
    if path.suffix.lower() not in SUFFIXES:
        raise ConfigError(f"{path}: a glTF file is named .glb (binary) or .gltf (JSON)")
    if not isinstance(motion, Motion):
        raise ConfigError(
            f"{path}: a point motion (joint positions, no rotations) cannot be written as a glTF "
            "skin: write it as a position CSV"
        )
    if not np.all(np.isfinite(motion.values)):
        raise ValueError(f"{path}: the motion has non-finite channel values")
    motion = gltf_motion(motion, layout)
    unit, scale = metres_per_unit(motion.skeleton, units)
    gltf, blob = _build(motion, unit, scale)
    if path.suffix.lower() == ".glb":
        gltf.set_binary_blob(blob)
        atomic_write_bytes(path, b"".join(gltf.save_to_bytes()))
    else:
        gltf.buffers[0].uri = "data:application/octet-stream;base64," + base64.b64encode(
            blob
        ).decode("ascii")
        atomic_write_text(path, gltf.gltf_to_json() + "\n")
    return path


class _Buffers:
    """One binary buffer of 4-byte aligned views, and the accessors on them."""

    def __init__(self, gltf: gl.GLTF2) -> None:
        self.gltf = gltf
        self.blob = bytearray()

    def accessor(
        self, data: np.ndarray, kind: str, component: int, target: int | None = None,
        bounds: bool = False,
    ) -> int:  # fmt: skip
        data = np.ascontiguousarray(data)
        self.blob += b"\0" * (-len(self.blob) % 4)
        view = gl.BufferView(
            buffer=0, byteOffset=len(self.blob), byteLength=data.nbytes, target=target
        )
        self.blob += data.tobytes()
        self.gltf.bufferViews.append(view)
        flat = data.reshape(len(data), -1)
        acc = gl.Accessor(
            bufferView=len(self.gltf.bufferViews) - 1,
            componentType=component,
            count=len(data),
            type=kind,
            min=flat.min(axis=0).tolist() if bounds and len(data) else None,
            max=flat.max(axis=0).tolist() if bounds and len(data) else None,
        )
        self.gltf.accessors.append(acc)
        return len(self.gltf.accessors) - 1


def _build(motion: Motion, unit: str, scale: float) -> tuple[gl.GLTF2, bytes]:
    sk = motion.skeleton
    n_joints, n_points = sk.n_joints, sk.n_joints + len(sk.end_parents)
    names = list(sk.names) + [f"{sk.names[p]}_end" for p in sk.end_parents]
    parents = sk.point_parents(include_end_sites=True)
    local = np.concatenate([sk.offsets, sk.end_offsets], axis=0) * scale
    rest = rest_points(sk) * scale
    gltf = gl.GLTF2(
        asset=gl.Asset(
            version="2.0",
            generator="affectmotion",
            extras={"source_units": unit, "metres_per_unit": scale, "fps": motion.fps},
        )
    )
    buffers = _Buffers(gltf)
    for k in range(n_points):
        gltf.nodes.append(gl.Node(name=names[k], translation=local[k].tolist()))
    for k in range(1, n_points):
        gltf.nodes[int(parents[k])].children.append(k)

    # the skin: every node a joint; the rest pose has no rotation, so each inverse bind matrix
    # is a translation by minus the node's rest position (column-major 4x4)
    ibm = np.broadcast_to(np.eye(4, dtype=np.float32), (n_points, 4, 4)).copy()
    ibm[:, 3, :3] = -rest
    gltf.skins.append(
        gl.Skin(
            name=motion.name or "skeleton",
            joints=list(range(n_points)),
            skeleton=0,
            inverseBindMatrices=buffers.accessor(ibm, gl.MAT4, _FLOAT),
        )
    )
    gltf.meshes.append(_bone_mesh(buffers, sk, rest, parents, n_joints))
    gltf.materials.append(
        gl.Material(
            name="bone",
            pbrMetallicRoughness=gl.PbrMetallicRoughness(
                baseColorFactor=[0.85, 0.6, 0.35, 1.0], metallicFactor=0.0, roughnessFactor=0.8
            ),
        )
    )
    gltf.nodes.append(gl.Node(name="figure", mesh=0, skin=0))
    gltf.scenes.append(gl.Scene(name=motion.name or "scene", nodes=[0, n_points]))
    gltf.scene = 0
    if motion.n_frames:
        gltf.animations.append(_animation(buffers, motion, scale))
    gltf.buffers.append(gl.Buffer(byteLength=len(buffers.blob)))
    return gltf, bytes(buffers.blob)


def _bone_mesh(
    buffers: _Buffers, sk: Skeleton, rest: np.ndarray, parents: np.ndarray, n_joints: int
) -> gl.Mesh:
    """Octahedral bones (head, a square ring at a fifth of the length, tail) in the rest pose,
    flat-shaded (three vertices per face), each bound to its parent joint."""
    bare_root = len(sk.children(0)) == 1 and 0 not in sk.end_parents.tolist()
    positions, normals, joints = [], [], []
    for k in range(1, len(parents)):
        p = int(parents[k])
        head, tail = rest[p], rest[k]
        length = float(np.linalg.norm(tail - head))
        if length < 1e-6 or (p == 0 and bare_root):
            continue
        d = (tail - head) / length
        a = np.array([1.0, 0.0, 0.0]) if abs(d[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        u = np.cross(d, a)
        u /= np.linalg.norm(u)
        w = np.cross(d, u)
        r = min(BONE_WIDTH * length, MAX_BONE_WIDTH_M)
        centre = head + 0.2 * length * d
        ring = [centre + r * v for v in (u, w, -u, -w)]
        for i in range(4):
            for tip in (head, tail):
                tri = [tip, ring[i], ring[(i + 1) % 4]]
                n = np.cross(tri[1] - tri[0], tri[2] - tri[0])
                if n @ (sum(tri) / 3 - centre) < 0:  # wind counter-clockwise seen from outside
                    tri[1], tri[2] = tri[2], tri[1]
                    n = -n
                positions += tri
                normals += [n / np.linalg.norm(n)] * 3
                joints += [p] * 3
    if not positions:  # a skeleton of one joint: a point-sized bone keeps the mesh valid
        positions, normals, joints = [rest[0]] * 3, [np.array([0.0, 1.0, 0.0])] * 3, [0] * 3
    n_vertices = len(positions)
    if n_joints > 65536:
        raise ConfigError(f"a glTF skin holds at most 65536 joints, this skeleton has {n_joints}")
    joint_type = _UBYTE if n_joints <= 256 else _USHORT
    joints_0 = np.zeros((n_vertices, 4), dtype=np.uint8 if joint_type == _UBYTE else np.uint16)
    joints_0[:, 0] = joints
    weights_0 = np.zeros((n_vertices, 4), dtype=np.float32)
    weights_0[:, 0] = 1.0
    attributes = gl.Attributes(
        POSITION=buffers.accessor(
            np.asarray(positions, np.float32), gl.VEC3, _FLOAT, gl.ARRAY_BUFFER, bounds=True
        ),
        NORMAL=buffers.accessor(np.asarray(normals, np.float32), gl.VEC3, _FLOAT, gl.ARRAY_BUFFER),
        JOINTS_0=buffers.accessor(joints_0, gl.VEC4, joint_type, gl.ARRAY_BUFFER),
        WEIGHTS_0=buffers.accessor(weights_0, gl.VEC4, _FLOAT, gl.ARRAY_BUFFER),
    )
    return gl.Mesh(name="bones", primitives=[gl.Primitive(attributes=attributes, material=0)])


def _animation(buffers: _Buffers, motion: Motion, scale: float) -> gl.Animation:
    """Rotation channels (every joint with rotation channels) and translation channels (every
    joint with position channels), LINEAR, sharing one time accessor."""
    sk = motion.skeleton
    times = (np.arange(motion.n_frames) / motion.fps).astype(np.float32)
    time_acc = buffers.accessor(times, gl.SCALAR, _FLOAT, bounds=True)
    quats = np.zeros((motion.n_frames, sk.n_joints, 4))
    quats[..., 3] = 1.0  # joints without rotation channels: the identity (no channel written)
    has_rotation = np.zeros(sk.n_joints, dtype=bool)
    for order, joints, cols in sk.rotation_groups():
        quats[:, joints] = euler_quaternions(order, motion.values[:, cols])
        has_rotation[joints] = True
    quats = continuous_quaternions(quats / np.linalg.norm(quats, axis=-1, keepdims=True))
    anim = gl.Animation(name=motion.name or "motion")

    def channel(node: int, path: str, values: np.ndarray) -> None:
        kind = gl.VEC4 if path == "rotation" else gl.VEC3
        out = buffers.accessor(values.astype(np.float32), kind, _FLOAT)
        sampler = gl.AnimationSampler(input=time_acc, output=out, interpolation="LINEAR")
        anim.samplers.append(sampler)
        target = gl.AnimationChannelTarget(node=node, path=path)
        anim.channels.append(gl.AnimationChannel(sampler=len(anim.samplers) - 1, target=target))

    for j in range(sk.n_joints):
        cols = sk.position_columns(j)
        if cols:
            channel(j, "translation", motion.values[:, cols] * scale)
        if has_rotation[j]:
            channel(j, "rotation", quats[:, j])
    return anim
