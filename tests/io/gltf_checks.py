"""Structural checks of a GLB, after the Khronos glTF validator's rules that our files could break
(the project checks its files with the validator itself; these run without node)."""

from __future__ import annotations

import json
import struct

import numpy as np

_SIZE = {5126: 4, 5121: 1, 5123: 2, 5125: 4}
_DT = {5126: np.float32, 5121: np.uint8, 5123: np.uint16, 5125: np.uint32}
_N = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}


def glb_problems(path) -> list[str]:
    """Every violation found (empty = clean): container, buffer views, accessors, node tree, skin,
    skinning attributes, animation samplers and channels."""
    raw = open(path, "rb").read()
    out = []
    magic, version, length = struct.unpack_from("<III", raw, 0)
    if magic != 0x46546C67 or version != 2 or length != len(raw):
        return [f"bad GLB header {magic:#x} v{version} length {length} != {len(raw)}"]
    jlen, jtype = struct.unpack_from("<II", raw, 12)
    gl = json.loads(raw[20:20 + jlen])
    blen, btype = struct.unpack_from("<II", raw, 20 + jlen)
    blob = raw[28 + jlen:28 + jlen + blen]
    if jtype != 0x4E4F534A or btype != 0x004E4942 or jlen % 4 or blen % 4:
        out.append("chunk types or 4-byte chunk alignment wrong")

    def walk(x, where="$"):
        if isinstance(x, dict):
            for k, v in x.items():
                walk(v, f"{where}.{k}")
        elif isinstance(x, list):
            if not x:
                out.append(f"empty array at {where}")
            for i, v in enumerate(x):
                walk(v, f"{where}[{i}]")
    walk(gl)
    views = gl["bufferViews"]
    for i, v in enumerate(views):
        if v.get("byteOffset", 0) + v["byteLength"] > gl["buffers"][0]["byteLength"]:
            out.append(f"bufferView {i} beyond the buffer")
    data = []
    for i, a in enumerate(gl["accessors"]):
        v = views[a["bufferView"]]
        size = _SIZE[a["componentType"]]
        off = v.get("byteOffset", 0) + a.get("byteOffset", 0)
        n = _N[a["type"]] * a["count"]
        if off % size or n * size > v["byteLength"]:
            out.append(f"accessor {i} misaligned or beyond its view")
            data.append(None)
            continue
        arr = np.frombuffer(blob, _DT[a["componentType"]], n, off).reshape(a["count"], -1)
        data.append(arr)
        if "min" in a and (not np.allclose(arr.min(0), a["min"]) or not np.allclose(arr.max(0), a["max"])):
            out.append(f"accessor {i} min/max do not match its data")
        if a["componentType"] == 5126 and not np.isfinite(arr).all():
            out.append(f"accessor {i} holds NaN/inf")
    nodes = gl["nodes"]
    parent = {}
    for i, n in enumerate(nodes):
        for c in n.get("children", []):
            if c in parent:
                out.append(f"node {c} has two parents")
            parent[c] = i
        if "rotation" in n and abs(np.linalg.norm(n["rotation"]) - 1) > 1e-5:
            out.append(f"node {i} rotation not unit")
    for i in range(len(nodes)):  # no cycles
        seen, j = set(), i
        while j in parent:
            if j in seen:
                out.append(f"node cycle through {i}")
                break
            seen.add(j)
            j = parent[j]
    if any("cycle" in o or "two parents" in o for o in out):
        return out  # the tree walks below would not end
    roots = set(gl["scenes"][gl.get("scene", 0)]["nodes"])
    if any(r in parent for r in roots):
        out.append("a scene root has a parent")

    def root(j):
        while j in parent:
            j = parent[j]
        return j
    if {root(i) for i in range(len(nodes))} - roots:
        out.append("nodes outside the scene")
    for m_i, n in enumerate(nodes):
        if "skin" in n and m_i in parent:
            out.append(f"skinned mesh node {m_i} is not a root")
    for skin in gl.get("skins", []):
        joints = skin["joints"]
        if len(set(joints)) != len(joints):
            out.append("skin joints repeated")
        sk = skin.get("skeleton")
        for j in joints:
            k = j
            while k != sk and k in parent:
                k = parent[k]
            if k != sk:
                out.append(f"joint {j} does not descend from the skin's skeleton {sk}")
        ibm = data[skin["inverseBindMatrices"]].reshape(-1, 4, 4)
        if len(ibm) != len(joints) or not np.allclose(ibm[:, :3, 3], 0) or not np.allclose(ibm[:, 3, 3], 1):
            out.append("inverseBindMatrices count or affine form wrong (column-major)")
        for mesh_i, n in enumerate(nodes):
            if n.get("skin") is None:
                continue
            for prim in gl["meshes"][n["mesh"]]["primitives"]:
                ja, wa = data[prim["attributes"]["JOINTS_0"]], data[prim["attributes"]["WEIGHTS_0"]]
                if ja.max() >= len(joints):
                    out.append("JOINTS_0 index beyond the skin's joints")
                if (wa < 0).any() or np.abs(wa.sum(1) - 1).max() > 2e-3 * 4:  # validator: 2e-3 per weight
                    out.append("WEIGHTS_0 negative or not normalised")
                dup = [(r[r_w > 0].tolist()) for r, r_w in zip(ja, wa)]
                if any(len(set(d)) != len(d) for d in dup):
                    out.append("JOINTS_0 repeats a joint with non-zero weight")
    for anim in gl.get("animations", []):
        targets = [(c["target"]["node"], c["target"]["path"]) for c in anim["channels"]]
        if len(set(targets)) != len(targets):
            out.append("animation channels repeat a target")
        for s in anim["samplers"]:
            t, v = data[s["input"]].ravel(), data[s["output"]]
            if "min" not in gl["accessors"][s["input"]] or (np.diff(t) <= 0).any():
                out.append("animation input lacks min/max or is not strictly increasing")
            if len(v) != len(t):
                out.append("sampler output count differs from its input")
            if v.shape[1] == 4 and np.abs(np.linalg.norm(v, axis=1) - 1).max() > 1e-5:
                out.append("rotation output not unit quaternions")
    return out
