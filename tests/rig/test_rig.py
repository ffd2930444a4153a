import numpy as np
import pytest
import rig_doubles as dbl

from rig2wave.domain import LANDMARK_JOINTS, Mesh, Motion, forward_kinematics, skinning_transforms
from rig2wave.errors import ConfigError, InputError
from rig2wave.rig import RigConfig, compute_skin_weights, lift_skeleton, skeleton_layout
from rig2wave.rig.geometry import ZCrossings, cotan_laplacian, triangle_coverage


@pytest.fixture(scope="module")
def mesh():
    return dbl.make_mesh(0.02)


@pytest.fixture(scope="module")
def rig(mesh):
    skel = lift_skeleton(dbl.joints2d(), mesh, dbl.FRAMING)
    sj, sw = compute_skin_weights(mesh, skel, RigConfig())
    return skel, sj, sw


# ---------------------------------------------------------------- geometry kernels

def test_triangle_coverage_exact_on_one_triangle():
    xy = np.array([[0.0, 0.0], [3.0, 0.0], [0.0, 3.0]]) + 0.25  # cells (r, c) with c + r <= 2 (+ edge)
    f, r, c, bary = triangle_coverage(xy, np.array([[0, 1, 2]]), (8, 8))
    got = set(zip(r.tolist(), c.tolist()))
    assert got == {(rr, cc) for rr in range(1, 4) for cc in range(1, 4) if (rr - 0.25) + (cc - 0.25) <= 3.0}
    p = bary @ xy
    assert np.allclose(p, np.stack([c, r], 1))


def test_zcrossings_inside_matches_analytic_field(mesh):
    body = mesh.faces[(mesh.part[mesh.faces] == 0).all(1)]
    zc = ZCrossings.build(mesh.vertices, body, 0.01)
    g = np.random.default_rng(0).uniform([-0.8, 0.0, -0.2], [0.8, 1.75, 0.2], (20000, 3))
    sdf = np.linalg.norm(g - np.array(dbl.HEAD[0]), axis=-1) - dbl.HEAD[1]
    for a, b, r in dbl.CAPSULES:
        sdf = np.minimum(sdf, dbl._capsule(g, dbl.JOINTS3D[a], dbl.JOINTS3D[b], r))
    far = np.abs(sdf) > 0.02  # off the marching-cubes surface error
    assert (sdf[far] < 0).sum() > 500
    assert np.array_equal(zc.inside(g[far]), sdf[far] < 0)


def test_cotan_laplacian_on_a_square():
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    f = np.array([[0, 1, 2], [0, 2, 3]])
    K, mass = cotan_laplacian(v, f)
    K = K.toarray()
    assert np.allclose(K, K.T) and np.allclose(K.sum(1), 0)
    # edge 0-2 is opposite two right angles (cot 90 = 0); edge 0-1 is opposite a 45 degree corner
    assert np.isclose(K[0, 2], 0.0) and np.isclose(K[0, 1], -0.5)
    assert np.isclose(mass.sum(), 1.0)


# ---------------------------------------------------------------- skeleton

def test_lift_skeleton_recovers_known_joints(mesh, rig):
    skel = rig[0]
    for n, p in zip(skel.names, skel.rest_positions):
        if n in ("nose", "right_eye", "left_eye", "right_ear", "left_ear"):
            # on the front surface of the head sphere
            c, r = dbl.HEAD
            assert abs(np.linalg.norm(p - np.array(c)) - r) < 0.01, n
            assert p[2] > 0.02, n
        else:
            assert np.allclose(p, dbl.JOINTS3D[n], atol=0.01), (n, p)


def test_missing_and_unknown_joints_are_clear_errors(mesh):
    j = dbl.joints2d()
    del j["left_forearm"]
    with pytest.raises(InputError, match="left_forearm"):
        lift_skeleton(j, mesh, dbl.FRAMING)
    j = dbl.joints2d()
    j["tail"] = np.array([1.0, 2.0])
    with pytest.raises(InputError, match="tail"):
        lift_skeleton(j, mesh, dbl.FRAMING)


def test_extra_arm_builds_an_extended_skeleton():
    mesh = dbl.make_mesh(0.02, extra_arm=True)
    j = dbl.joints2d(extra_arm=True)
    names, parents = skeleton_layout(j.keys())
    assert names[-3:] == ["right_arm_2", "right_forearm_2", "right_hand_2"]
    assert names[parents[names.index("right_arm_2")]] == "right_shoulder"
    assert names[parents[names.index("right_hand_2")]] == "right_forearm_2"
    skel = lift_skeleton(j, mesh, dbl.FRAMING)
    assert np.allclose(skel.rest_positions[-3:], list(dbl.EXTRA_ARM.values()), atol=0.01)
    sj, sw = compute_skin_weights(mesh, skel)
    assert np.abs(sw.astype(np.float64).sum(1) - 1).max() < 1e-6
    on = lambda names: np.isin(sj, [skel.index(n) for n in names]) & (sw > 0)
    arm2 = on(["right_forearm_2"]).any(1)
    # vertices near the extra forearm follow it; the canonical right forearm does not take them
    a, b = np.array(dbl.EXTRA_ARM["right_forearm_2"]), np.array(dbl.EXTRA_ARM["right_hand_2"])
    near = np.linalg.norm(mesh.vertices - 0.5 * (a + b), axis=1) < 0.06
    assert near.sum() > 10 and arm2[near].all() and not on(["right_forearm"])[near].any()
    assert not (arm2[:, None] & on([n for n in skel.names if n.startswith("left_")])).any()


# ---------------------------------------------------------------- weights

def test_weights_partition_of_unity_bounds_and_influences(mesh, rig):
    skel, sj, sw = rig
    assert sj.shape == (mesh.num_vertices, 4) and sj.dtype == np.int32 and sw.dtype == np.float32
    assert np.abs(sw.astype(np.float64).sum(1) - 1).max() < 1e-6
    assert sw.min() >= 0 and sw.max() <= 1
    assert ((sw > 0).sum(1) <= 4).all()
    landmarks = [skel.index(n) for n in LANDMARK_JOINTS]
    assert not np.isin(sj[sw > 0], landmarks).any()


def test_hair_only_on_head_and_neck(mesh, rig):
    skel, sj, sw = rig
    hair = mesh.part == 1
    used = set(sj[hair][sw[hair] > 0].tolist())
    assert used <= {skel.index("head"), skel.index("neck")} and skel.index("head") in used


def test_right_arm_bone_moves_no_left_arm_vertex(mesh, rig):
    skel, sj, sw = rig
    J = skel.num_joints
    R = np.broadcast_to(np.eye(3, dtype=np.float32), (1, J, 3, 3)).copy()
    c, s = np.cos(1.0), np.sin(1.0)
    for n in ("right_shoulder", "right_arm", "right_forearm", "right_up_leg"):
        R[0, skel.index(n)] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    motion = Motion(R, skel.rest_positions[None, 0], 30.0)
    S = skinning_transforms(skel, forward_kinematics(skel, motion))[0]
    moved = np.linalg.norm(dbl.lbs(mesh.vertices, sj, sw, S) - mesh.vertices, axis=1)
    x = mesh.vertices[:, 0]
    left_arm = (x > dbl.JOINTS3D["left_arm"][0]) & (mesh.part == 0)
    right_arm = x < dbl.JOINTS3D["right_forearm"][0]
    assert left_arm.sum() > 100
    right_joints = [skel.index(n) for n in skel.names if n.startswith("right_")]
    left_leg = (x > 0.04) & (mesh.vertices[:, 1] < 0.8)
    for region in (left_arm, left_leg):
        assert not (np.isin(sj[region], right_joints) & (sw[region] > 0)).any()
        assert moved[region].max() < 1e-6  # float32 rounding of S only
    assert moved[right_arm].min() > 0.05  # the test can fail: the right arm does move


def test_rest_pose_reproduces_mesh_exactly(mesh, rig):
    skel, sj, sw = rig
    S = skinning_transforms(skel, forward_kinematics(skel, Motion(
        np.broadcast_to(np.eye(3, dtype=np.float32), (1, skel.num_joints, 3, 3)),
        skel.rest_positions[None, 0], 30.0)))[0]
    assert np.abs(dbl.lbs(mesh.vertices, sj, sw, S) - mesh.vertices).max() < 1e-6


def test_near_bone_vertices_are_rigid(mesh, rig):
    skel, sj, sw = rig
    a, b = np.array(dbl.JOINTS3D["left_forearm"]), np.array(dbl.JOINTS3D["left_hand"])
    t = ((mesh.vertices - a) @ (b - a)) / ((b - a) @ (b - a))
    mid = (t > 0.33) & (t < 0.66) & (mesh.part == 0) & (np.linalg.norm(mesh.vertices - a, axis=1) < 0.4)
    fw = np.where(sj[mid] == skel.index("left_forearm"), sw[mid], 0).sum(1)
    assert mid.sum() > 20 and fw.min() > 0.85 and np.median(fw) > 0.9  # surface vertices, middle third


def test_bad_config_refused():
    with pytest.raises(ConfigError, match="max_influences"):
        RigConfig(max_influences=5).validate()


def test_mesh_without_body_refused():
    m = dbl.make_mesh(0.04)
    with pytest.raises(InputError, match="body"):
        lift_skeleton(dbl.joints2d(), Mesh(m.vertices, m.faces, np.ones(m.num_vertices, np.uint8)), dbl.FRAMING)


def test_preview_views_and_skeleton_overlay():
    from rig2wave.rig.preview import BONE_COLOUR, render_preview

    ch = dbl.make_character(0.03)
    img = render_preview(ch, size=160)
    assert img.shape == (160, 480, 3) and img.dtype == np.uint8
    front, side, back = img[:, :160], img[:, 160:320], img[:, 320:]
    fg = [(p[20:] < 250).any(axis=2) for p in (front, side, back)]  # below the view labels
    # the double is left/right symmetric: the back view's silhouette mirrors the front's
    mirrored = np.roll(fg[2][:, ::-1], 1, axis=1)  # back column c shows world x of front column size - c
    iou = (fg[0] & mirrored).sum() / (fg[0] | mirrored).sum()
    assert iou > 0.95 and fg[1].sum() < 0.6 * fg[0].sum()  # the side view is narrower
    assert (np.abs(front.astype(int) - BONE_COLOUR).sum(axis=2) < 30).sum() > 50  # bones drawn
    # the body layer shows its own textures when the character has them
    import dataclasses

    green = np.zeros_like(ch.texture_front)
    green[..., 1] = 200
    own = render_preview(dataclasses.replace(ch, texture_body_front=green, texture_body_back=green), size=160)
    changed = (own != img).any(axis=2)
    g = own[changed].astype(int)
    assert changed.sum() > 0.5 * sum(f.sum() for f in fg) and (g[:, 1] > g[:, 0] + 40).mean() > 0.9


def test_arms_barely_drag_the_waist(mesh, rig):
    skel, sj, sw = rig
    v = mesh.vertices
    waist = (v[:, 1] > 0.95) & (v[:, 1] < 1.15) & (np.abs(v[:, 0]) < 0.13) & (mesh.part == 0)
    arms = [skel.index(n) for n in skel.names if n.endswith(("_arm", "_forearm", "_hand", "_shoulder"))]
    wa = np.where(np.isin(sj[waist], arms), sw[waist], 0).sum(1)
    assert waist.sum() > 100 and wa.max() < 0.05  # 0.065 with Pinocchio's heat_scale = 1


def test_lu_solve_many_matches_superlu_per_column_solve(mesh):
    """The fast all-columns triangular solve against SuperLU's own solve (the slow reference)."""
    import scipy.sparse as sp
    from scipy.sparse.linalg import splu

    from rig2wave.rig.weights import lu_solve_many

    v, f = mesh.vertices.astype(np.float64), mesh.faces.astype(np.int64)
    K, mass = cotan_laplacian(v, f)
    H = np.random.default_rng(0).uniform(0.0, 50.0, len(v))
    A = (K + sp.diags(mass * H)).tocsc()
    B = np.random.default_rng(1).normal(size=(len(v), 5))
    lu = splu(A, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
    X = lu_solve_many(lu, B)
    np.testing.assert_allclose(X, lu.solve(B), rtol=0, atol=1e-9 * np.abs(X).max())
    np.testing.assert_allclose(A @ X, B, rtol=0, atol=1e-8 * np.abs(B).max())
