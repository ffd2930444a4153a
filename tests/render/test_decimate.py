"""The simplified render mesh: within the budget, on the surface, attributes carried exactly where they
are constant, deterministic, and drawn with the same silhouette."""

import numpy as np
import pytest
import trimesh

from rig2wave.render.camera import Camera
from rig2wave.render.decimate import face_budget, simplify
from rig2wave.render.raster import Rasterizer

pytest.importorskip("fast_simplification")


def _two_spheres():
    """Two unit-radius icospheres (5120 faces each) at x = -1.5 and +1.5: parts 0 and 1, bound to
    joints 0 and 1, attr 0.25 and 0.75."""
    s = trimesh.creation.icosphere(subdivisions=4)
    v = np.concatenate([s.vertices + [-1.5, 0, 0], s.vertices + [1.5, 0, 0]]).astype(np.float32)
    f = np.concatenate([s.faces, s.faces + len(s.vertices)]).astype(np.int32)
    n = np.concatenate([s.vertex_normals, s.vertex_normals]).astype(np.float32)
    side = np.repeat([0, 1], len(s.vertices))
    joints = np.stack([side, 1 - side], 1).astype(np.int32)
    weights = np.stack([np.ones(len(v)), np.zeros(len(v))], 1).astype(np.float32)
    return v, f, n, side.astype(np.float32), 0.25 + 0.5 * side.astype(np.float32), joints, weights


def test_within_budget_is_the_mesh_itself():
    v, f, n, part, attr, j, w = _two_spheres()
    rm = simplify(v, f, n, part, attr, j, w, 2, max_faces=len(f))
    assert not rm.simplified and np.array_equal(rm.faces, f) and np.array_equal(rm.vertices, v)
    assert rm.carry(v) is not None and np.array_equal(rm.carry(v), v)
    assert face_budget(10) == 4000 and face_budget(500) == 8000


def test_simplified_mesh_keeps_surface_and_attributes():
    v, f, n, part, attr, j, w = _two_spheres()
    rm = simplify(v, f, n, part, attr, j, w, 2, max_faces=1000)
    assert rm.simplified and 900 <= len(rm.faces) <= 1000 and rm.faces.max() < rm.num_vertices
    centre = np.where(rm.part[:, None] == 0, [-1.5, 0, 0], [1.5, 0, 0])
    r = np.linalg.norm(rm.vertices - centre, axis=1)
    assert np.abs(r - 1).max() < 0.02  # on the sphere
    np.testing.assert_allclose(np.linalg.norm(rm.normals, axis=1), 1, atol=1e-5)
    assert (np.sum(rm.normals * (rm.vertices - centre), 1) > 0.95).all()  # outward
    # constant per sphere: carried (to float rounding), and no group mixes the two parts
    assert set(np.unique(rm.part)) == {0.0, 1.0}
    np.testing.assert_allclose(rm.attr, 0.25 + 0.5 * rm.part, atol=1e-6)
    np.testing.assert_array_equal(rm.skin_joints[:, 0], rm.part)
    np.testing.assert_allclose(rm.skin_weights.sum(1), 1, atol=1e-6)
    assert np.array_equal(part[rm.groups == 0], np.full((rm.groups == 0).sum(), rm.part[0]))
    # per-frame data: the mean over each group; of a field linear in position, the group centroid
    x = np.stack([v, 2 * v]).astype(np.float32)  # (2, V, 3)
    c = rm.carry(x)
    assert c.shape == (2, rm.num_vertices, 3)
    np.testing.assert_allclose(c[1], 2 * c[0], rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(c[0], rm.vertices, atol=0.1)
    again = simplify(v, f, n, part, attr, j, w, 2, max_faces=1000)  # deterministic
    assert np.array_equal(again.faces, rm.faces) and np.array_equal(again.vertices, rm.vertices)


def test_simplified_silhouette_matches():
    from rig2wave.domain import Framing

    v, f, n, part, attr, j, w = _two_spheres()
    rm = simplify(v, f, n, part, attr, j, w, 2, max_faces=1500)
    cam = Camera.fit(96, 64, v)
    tex = np.full((8, 8, 3), 128, np.uint8)
    out = []
    with Rasterizer(96, 64, cull_back_faces=True) as r:
        r.set_textures(tex, tex, Framing((8, 8), (4.0, 4.0), 1.0))
        for m in ((f, v, n, part, attr), (rm.faces, rm.vertices, rm.normals, rm.part, rm.attr)):
            r.set_mesh(*m)
            out.append(r.render(m[1], cam, 0, ("alpha", "part", "attr")))
    a, b = out[0]["alpha"], out[1]["alpha"]
    assert (a != b).sum() <= 0.01 * a.sum()
    both = a & b
    np.testing.assert_array_equal(out[0]["part"][both], out[1]["part"][both])
    np.testing.assert_allclose(out[0]["attr"][both], out[1]["attr"][both], atol=1e-6)


def test_carry_subset_equals_carry_of_the_full_array():
    v, f, n, part, attr, j, w = _two_spheres()
    rng = np.random.default_rng(0)
    idx = np.sort(rng.choice(len(v), 300, replace=False))
    x = rng.normal(size=(300, 3)).astype(np.float32)
    full = np.zeros((len(v), 3), np.float32)
    full[idx] = x
    for budget in (len(f), 1000):  # the mesh itself, simplified
        rm = simplify(v, f, n, part, attr, j, w, 2, max_faces=budget)
        np.testing.assert_allclose(rm.carry_subset(idx)(x), rm.carry(full), atol=1e-6)


#: A thin hair tip (2 x 20 cm, 28 vertices, 0.1 mm units) of a plain build of the test set's chibi_bob_dress:
#: replaying the collapses of its mesh dropped all of them (group -1) and bincount refused the render mesh.
SLIVER_V = [[-929, 19, 0], [-1005, 0, 0], [-929, 0, -18], [-929, 0, 18], [-796, 20, 0], [-796, 0, -13], [-796, 0, 13], [-663,
    24, 0], [-663, 0, -13], [-663, 0, 13], [-614, 0, 0], [665, 20, 0], [616, 0, 0], [665, 0, -13], [665, 0, 13],
    [798, 20, 0], [798, 0, -13], [798, 0, 13], [931, 14, 0], [931, 0, -14], [931, 0, 14], [975, 0, 0], [-929, -25,
    0], [-796, -15, 0], [-663, -14, 0], [665, -14, 0], [798, -16, 0], [931, -27, 0]]
SLIVER_F = [[2, 1, 0], [3, 0, 1], [2, 0, 4], [2, 4, 5], [0, 3, 6], [0, 6, 4], [5, 4, 7], [5, 7, 8], [4, 6, 9], [4, 9, 7], [10,
    8, 7], [10, 7, 9], [13, 12, 11], [14, 11, 12], [13, 11, 15], [13, 15, 16], [11, 14, 17], [11, 17, 15], [16, 15,
    18], [16, 18, 19], [15, 17, 20], [15, 20, 18], [21, 19, 18], [21, 18, 20], [2, 22, 1], [22, 3, 1], [5, 23, 22],
    [5, 22, 2], [23, 6, 3], [23, 3, 22], [8, 24, 23], [8, 23, 5], [24, 9, 6], [24, 6, 23], [10, 24, 8], [24, 10,
    9], [13, 25, 12], [25, 14, 12], [16, 26, 25], [16, 25, 13], [26, 17, 14], [26, 14, 25], [19, 27, 26], [19, 26,
    16], [27, 20, 17], [27, 17, 26], [21, 27, 19], [27, 21, 20]]


def test_vertices_the_replay_drops_join_their_nearest_kept_vertex():
    s = trimesh.creation.icosphere(subdivisions=2)
    v = np.concatenate([np.float32(SLIVER_V) * 1e-4 + [0.3, 0, 0], 0.1 * s.vertices]).astype(np.float32)
    f = np.concatenate([SLIVER_F, s.faces + len(SLIVER_V)]).astype(np.int32)
    n = np.tile(np.float32([0, 0, 1]), (len(v), 1))
    z = np.zeros(len(v), np.float32)
    j, w = np.zeros((len(v), 1), np.int32), np.ones((len(v), 1), np.float32)
    rm = simplify(v, f, n, z, z, j, w, 1, max_faces=100)
    assert rm.simplified and len(rm.groups) == len(v) and rm.groups.min() >= 0
    near = np.linalg.norm(rm.vertices[rm.groups[:len(SLIVER_V)]] - v[:len(SLIVER_V)], axis=1)
    assert near.max() < 0.3  # the nearest kept vertex (the sphere's side facing the tip)
    assert rm.carry(v).shape == (rm.num_vertices, 3)
