"""Cloth-aware skinning weights (rig.cloth): a skirt follows the trunk and stays one sheet when the legs part."""

import numpy as np
import pytest
import rig_doubles as dbl
import scipy.sparse as sp
from scipy.spatial.transform import Rotation

from rig2wave.domain import Motion, forward_kinematics, skinning_transforms
from rig2wave.evaluation.quality import edge_stretch, edges_of
from rig2wave.rig import RigConfig, compute_skin_weights, lift_skeleton
from rig2wave.rig.cloth import clamped_stiffness, cloth_sheet, skirt_mask, trunk_of

H = 0.02


@pytest.fixture(scope="module")
def skirt():
    mesh = dbl.make_mesh(H, skirt=True)
    skel = lift_skeleton(dbl.joints2d(), mesh, dbl.FRAMING)
    sdi = dbl.skirt_sdi(mesh, H)
    plain = compute_skin_weights(mesh, skel, RigConfig(cloth_falloff=0.0), cloth=sdi)
    cloth = compute_skin_weights(mesh, skel, RigConfig(), cloth=sdi)
    return mesh, skel, sdi, plain, cloth


def dense(sj, sw, J):
    W = np.zeros((len(sj), J))
    np.add.at(W, (np.repeat(np.arange(len(sj)), 4), sj.ravel()), sw.ravel())
    return W


def legs_apart(skel, degrees=35.0):
    """One frame with both thighs abducted by ``degrees`` (a jumping jack)."""
    rot = np.tile(np.eye(3, dtype=np.float32), (1, skel.num_joints, 1, 1))
    for name, s in (("left_up_leg", 1.0), ("right_up_leg", -1.0)):
        rot[0, skel.index(name)] = Rotation.from_euler("z", s * degrees, degrees=True).as_matrix()
    world = forward_kinematics(skel, Motion(rot, skel.rest_positions[:1].astype(np.float32), 30.0))
    return skinning_transforms(skel, world)[0]


def test_cloth_weights_partition_of_unity_bounds_and_influences(skirt):
    mesh, skel, sdi, _, (sj, sw) = skirt
    assert sj.shape == sw.shape == (mesh.num_vertices, 4)
    assert np.abs(sw.astype(np.float64).sum(1) - 1.0).max() < 1e-6
    assert sw.min() >= 0.0 and sw.max() <= 1.0 + 1e-6
    assert ((sw > 0).sum(1) <= 4).all()
    assert np.all(np.diff(sw, axis=1) <= 1e-7)  # sorted, decreasing


def test_skirt_follows_the_hips_and_the_rest_of_the_body_keeps_bone_heat(skirt):
    mesh, skel, sdi, (pj, pw), (sj, sw) = skirt
    sheet = cloth_sheet(mesh.vertices, mesh.part, sdi, skel)
    assert sheet.sum() > 500
    W = dense(sj, sw, skel.num_joints)
    side = sheet & (mesh.vertices[:, 1] > 0.65) & (mesh.vertices[:, 1] < 0.85)  # well inside the sheet
    assert W[side, skel.index("hips")].mean() > 0.9
    off = ~sheet
    np.testing.assert_array_equal(sj[off], pj[off])
    np.testing.assert_array_equal(sw[off], pw[off])


def test_cloth_weights_are_smooth_across_the_sheet(skirt):
    mesh, skel, sdi, plain, cloth = skirt
    sheet = cloth_sheet(mesh.vertices, mesh.part, sdi, skel)
    e = edges_of(mesh.faces)
    e = e[sheet[e[:, 0]] & sheet[e[:, 1]]]
    length = np.linalg.norm(mesh.vertices[e[:, 0]] - mesh.vertices[e[:, 1]], axis=1)

    def gradient(sj, sw):  # |W_i - W_j|_1 / |e| per sheet edge, 1/m
        W = dense(sj, sw, skel.num_joints)
        return np.abs(W[e[:, 0]] - W[e[:, 1]]).sum(1) / np.maximum(length, 1e-4)

    g_plain, g_cloth = np.percentile(gradient(*plain), 99), np.percentile(gradient(*cloth), 99)
    assert g_plain > 40.0  # bone heat: a seam between the legs (measured 65 /m)
    assert g_cloth < 0.35 * g_plain and g_cloth < 25.0  # measured 16 /m


def test_skirt_does_not_tear_between_the_legs_when_they_part(skirt):
    mesh, skel, sdi, plain, cloth = skirt
    S = legs_apart(skel)
    side = (cloth_sheet(mesh.vertices, mesh.part, sdi, skel) & (mesh.vertices[:, 1] > 0.6)).astype(np.float32)
    rest = mesh.vertices.astype(np.float64)
    s_plain = edge_stretch(rest, dbl.lbs(rest, *plain, S)[None], mesh.faces, side)
    s_cloth = edge_stretch(rest, dbl.lbs(rest, *cloth, S)[None], mesh.faces, side)
    assert s_plain > 5.0  # measured 17.4
    assert s_cloth < 1.5  # measured 1.15


def test_no_cloth_leaves_bone_heat_unchanged(skirt):
    mesh, skel, _, (pj, pw), _ = skirt
    hair_only = (mesh.part == 1).astype(np.float32)  # SDI given, none of it on the body: no cloth
    above_waist = ((mesh.part == 0) & (mesh.vertices[:, 1] > 1.2)).astype(np.float32)  # torso behind long hair
    for sdi in (hair_only, above_waist):
        sj, sw = compute_skin_weights(mesh, skel, RigConfig(), cloth=sdi)
        np.testing.assert_array_equal(sj, pj)
        np.testing.assert_array_equal(sw, pw)


def test_suggested_skirt_without_sdi_gets_cloth_weights(skirt):
    mesh, skel, sdi, _, _ = skirt
    sj, sw = compute_skin_weights(mesh, skel, RigConfig(), cloth=None)
    W = dense(sj, sw, skel.num_joints)
    front = (np.abs(dbl._skirt(mesh.vertices.astype(np.float64))) < H) & (mesh.vertices[:, 1] > 0.65) \
        & (mesh.vertices[:, 1] < 0.8) & (np.abs(mesh.vertices[:, 0]) < 0.05)
    assert front.sum() > 5
    assert W[front, skel.index("hips")].min() > 0.5


def test_clamped_stiffness_is_an_m_matrix(skirt):
    mesh = skirt[0]
    K, mass = clamped_stiffness(mesh.vertices.astype(np.float64), mesh.faces)
    off = (K - sp.diags(K.diagonal())).tocoo()
    assert off.data.max() <= 0.0
    assert np.abs(np.asarray(K.sum(axis=1)).ravel()).max() < 1e-9
    assert mass.min() >= 0.0 and mass.sum() > 0.0


def test_trunk_of_moves_limbs_to_their_trunk_joint(skirt):
    skel = skirt[1]
    tr = trunk_of(skel)
    name = lambda j: skel.names[int(tr[skel.index(j)])]  # noqa: E731
    assert name("left_leg") == name("right_foot") == "hips"
    assert name("left_hand") == name("right_shoulder") == "chest"
    assert name("spine") == "spine" and name("head") == "head"


def test_skirt_suggestion_finds_the_skirt_and_not_a_pair_of_legs():
    for skirt in (True, False):
        mesh = dbl.make_mesh(H, skirt=skirt)
        skel = lift_skeleton(dbl.joints2d(), mesh, dbl.FRAMING)
        w = skirt_mask(mesh.vertices, mesh.part, skel, np.full(mesh.num_vertices, skel.index("hips")))
        assert (w is not None) == skirt
        if skirt:  # down to the hem, 1 there
            assert w.max() == 1.0 and mesh.vertices[w > 0, 1].min() < 0.6
