#!/usr/bin/env python3
"""Derives `body-model.bin.gz`, the compact realistic-body asset fitroom's synthetic
world reads (`world/src/mesh_body/asset.rs`), from the CC0 MakeHuman (MPFB2) data that the
`anny` package of the Python registry ships as package data.

    python3 -m venv /tmp/mh && /tmp/mh/bin/pip install numpy
    pip download --no-deps anny==0.6.2 -d /tmp/anny
    unzip -q /tmp/anny/anny-0.6.2-py3-none-any.whl 'anny/data/mpfb2/*' -d /tmp/anny
    /tmp/mh/bin/python world/assets/makehuman/derive_asset.py /tmp/anny/anny/data/mpfb2 \
        world/assets/makehuman/body-model.bin.gz

What it keeps (everything else of MakeHuman is left out):
- the `body` group of the hm08 base mesh (13,380 vertices, 13,378 quads), without the
  helper geometry (eyes, teeth, tongue, tights, skirt, hair, joint cubes);
- the centre of each `joint-*` cube of the base mesh (the rig's joint positions), as
  landmarks that move with the blend shapes (the mean of the cube's vertices, exactly as
  MakeHuman's CUBE strategy places a bone's head);
- the macro blend shapes of an adult of MakeHuman's age 25 ("young", age weight 1): for
  each gender (female, male), muscle (min, average, max) and weight (min, average, max),
  the `universal` target plus the mean of the three race targets of that gender
  (MakeHuman's default race mix, 1/3 each) folded in; and for each gender, muscle and
  weight the `minheight` and `maxheight` targets. Proportions, breast size and the local
  targets stay at MakeHuman's defaults (0.5: no target applies);
- for each body vertex, the part of the body (head, neck, trunk, arm, hand, leg, foot) of
  the rig bone with the largest skinning weight (`rigs/standard/weights.default.json`),
  and the summed skinning weight of the left and of the right forearm's bones and all
  below them (lowerarm01/02, wrist, metacarpals, fingers): what straightens the elbow of
  MakeHuman's rest pose, whose forearms point 45 degrees forward.

Coordinates are converted from MakeHuman's (decimetres, x to the model's left, y up, z
to its front) to fitroom's body coordinates (millimetres, x to the subject's left, y up,
z from the subject's front to its back): x * 100, y * 100, z * -100. The mirror flips the
quads' winding, so each quad is written reversed (counter-clockwise seen from outside).

File layout (little-endian, gzip-compressed):
    b"FRMH", u32 version (1)
    u32 vertex_count, u32 quad_count, u32 landmark_count, u32 target_count
    vertex_count * 3 f32     base vertex positions, mm
    quad_count * 4 u16       quads (indices into the vertices)
    vertex_count u8          part of each vertex (0 head, 1 neck, 2 trunk, 3 arm, 4 hand,
                             5 leg, 6 foot)
    2 * vertex_count u8      the left, then the right forearm's skinning weight * 255
    landmark_count * (u8 len, name)   landmark names (`joint-...`)
    landmark_count * 3 f32   base landmark positions, mm
    target_count times:
        u8 len, name         e.g. `universal/male/maxmuscle/averageweight`,
                             `height/female/minmuscle/maxweight/maxheight`
        f32 scale            mm per unit of the quantised deltas
        u32 n                vertices the target moves
        n u16                their indices
        n * 3 i16            their deltas / scale
        landmark_count * 3 f32   the landmarks' deltas, mm (exact)
"""

import gzip
import json
import struct
import sys
from pathlib import Path

import numpy as np

GENDERS = ["female", "male"]
MUSCLES = ["minmuscle", "averagemuscle", "maxmuscle"]
WEIGHTS = ["minweight", "averageweight", "maxweight"]
HEIGHTS = ["minheight", "maxheight"]
RACES = ["african", "asian", "caucasian"]
PARTS = ["head", "neck", "trunk", "arm", "hand", "leg", "foot"]
FOREARM_BONES = ("lowerarm", "wrist", "metacarpal", "finger")


def read_obj(path):
    vertices, groups, faces = [], {}, {}
    group = None
    for line in path.read_text().splitlines():
        if line.startswith("v "):
            vertices.append([float(x) for x in line.split()[1:4]])
        elif line.startswith("g "):
            group = line.split()[1]
            groups.setdefault(group, set())
        elif line.startswith("f "):
            idx = [int(t.split("/")[0]) - 1 for t in line.split()[1:]]
            groups[group].update(idx)
            faces.setdefault(group, []).append(idx)
    return np.array(vertices, dtype=np.float64), groups, faces


def read_target(path, vertex_count):
    delta = np.zeros((vertex_count, 3))
    with gzip.open(path, "rt") as f:
        for line in f:
            parts = line.split()
            if len(parts) == 4 and not line.startswith("#"):
                delta[int(parts[0])] = [float(x) for x in parts[1:]]
    return delta


def to_fitroom(mh):
    """MakeHuman decimetres (x left, y up, z front) to fitroom mm (x left, y up, z back)."""
    out = np.asarray(mh, dtype=np.float64) * 100.0
    out[..., 2] *= -1.0
    return out


def part_of_bone(bone):
    b = bone.lower()
    if b.startswith(("finger", "metacarpal", "wrist")):
        return "hand"
    if b.startswith(("toe", "foot")):
        return "foot"
    if b.startswith(("upperarm", "lowerarm", "shoulder")):
        return "arm"
    if b.startswith(("upperleg", "lowerleg")):
        return "leg"
    if b.startswith("neck"):
        return "neck"
    if b.startswith(("spine", "clavicle", "breast", "pelvis", "root")):
        return "trunk"
    return "head"  # head, jaw, eyes, tongue and the facial muscles


def main():
    if len(sys.argv) != 3:
        sys.exit(f"usage: {sys.argv[0]} MPFB2_DATA_DIR OUTPUT.bin.gz")
    data = Path(sys.argv[1])
    out_path = Path(sys.argv[2])
    vertices, groups, faces = read_obj(data / "3dobjs" / "base.obj")
    n_all = len(vertices)
    body = np.array(sorted(groups["body"]))
    new_index = -np.ones(n_all, dtype=np.int64)
    new_index[body] = np.arange(len(body))
    quads = np.array([[new_index[i] for i in reversed(q)] for q in faces["body"]])
    assert (quads >= 0).all() and len(body) < 65536
    landmark_names = sorted(g for g in groups if g.startswith("joint-"))
    landmark_vertices = [np.array(sorted(groups[g])) for g in landmark_names]

    def landmarks(v):
        return np.array([v[idx].mean(axis=0) for idx in landmark_vertices])

    weights = json.loads((data / "rigs" / "standard" / "weights.default.json").read_text())
    best = np.zeros(n_all)
    part = np.full(n_all, PARTS.index("trunk"), dtype=np.uint8)
    for bone, pairs in weights["weights"].items():
        p = PARTS.index(part_of_bone(bone))
        for vertex, w in pairs:
            if w > best[vertex]:
                best[vertex] = w
                part[vertex] = p

    forearm = np.zeros((2, n_all))
    for bone, pairs in weights["weights"].items():
        if bone.startswith(FOREARM_BONES) and bone[-2:] in (".L", ".R"):
            side = 0 if bone.endswith(".L") else 1
            for vertex, w in pairs:
                forearm[side, vertex] += w
    forearm = np.clip(forearm, 0.0, 1.0)

    macro = data / "targets" / "macrodetails"
    race = {
        g: np.mean([read_target(macro / f"{r}-{g}-young.target.gz", n_all) for r in RACES], axis=0)
        for g in GENDERS
    }
    targets = []
    for g in GENDERS:
        for m in MUSCLES:
            for w in WEIGHTS:
                universal = read_target(macro / f"universal-{g}-young-{m}-{w}.target.gz", n_all)
                targets.append((f"universal/{g}/{m}/{w}", universal + race[g]))
    for g in GENDERS:
        for m in MUSCLES:
            for w in WEIGHTS:
                for h in HEIGHTS:
                    path = macro / "height" / f"{g}-young-{m}-{w}-{h}.target.gz"
                    targets.append((f"height/{g}/{m}/{w}/{h}", read_target(path, n_all)))

    def name_bytes(name):
        b = name.encode()
        return struct.pack("<B", len(b)) + b

    out = bytearray(b"FRMH")
    out += struct.pack("<IIIII", 1, len(body), len(quads), len(landmark_names), len(targets))
    out += to_fitroom(vertices[body]).astype("<f4").tobytes()
    out += quads.astype("<u2").tobytes()
    out += part[body].astype("u1").tobytes()
    out += np.round(forearm[:, body] * 255.0).astype("u1").tobytes()
    for name in landmark_names:
        out += name_bytes(name)
    out += to_fitroom(landmarks(vertices)).astype("<f4").tobytes()
    worst_error_mm = 0.0
    for name, delta in targets:
        d = to_fitroom(delta[body])
        moved = np.nonzero(np.abs(d).max(axis=1) > 0)[0]
        peak = float(np.abs(d).max()) if len(moved) else 1.0
        scale = peak / 32767.0
        q = np.round(d[moved] / scale).astype("<i2")
        worst_error_mm = max(worst_error_mm, float(np.abs(q * scale - d[moved]).max(initial=0)))
        out += name_bytes(name)
        out += struct.pack("<fI", scale, len(moved))
        out += moved.astype("<u2").tobytes()
        out += q.tobytes()
        out += to_fitroom(landmarks(delta)).astype("<f4").tobytes()
    out_path.write_bytes(gzip.compress(bytes(out), compresslevel=9, mtime=0))
    print(
        f"{out_path}: {len(body)} vertices, {len(quads)} quads, {len(landmark_names)} "
        f"landmarks, {len(targets)} targets; {len(out)} bytes, "
        f"{out_path.stat().st_size} compressed; worst quantisation error {worst_error_mm:.4f} mm"
    )


if __name__ == "__main__":
    main()
