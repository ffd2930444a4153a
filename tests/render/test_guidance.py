"""SDI mask M_n: a vertex painted in the SDI mask is masked (1 = regenerate) in every frame where it
is visible and nowhere else; masked coarse and depth encodings."""

import numpy as np
from scipy.spatial.transform import Rotation

from rig2wave.domain import forward_kinematics, rest_motion, skinning_transforms
from rig2wave.render.camera import Camera
from rig2wave.render.guidance import GuidanceConfig, depth_to_uint16, frame_guidance, masked_coarse, sdi_mask
from rig2wave.render.raster import Rasterizer
from rig2wave.render.skinning import lbs
from synthetic import boxes_character


def turning_clip(c, F=8):
    m = rest_motion(c.skeleton, F)
    m.rotations[:, 0] = Rotation.from_euler("y", np.linspace(0, 2 * np.pi, F, endpoint=False)[:, None]).as_matrix()
    G = forward_kinematics(c.skeleton, m)
    return m, lbs(c.mesh.vertices, c.skin_joints, c.skin_weights, skinning_transforms(c.skeleton, G))


def test_sdi_mask_exactly_where_painted_vertices_are_visible():
    c = boxes_character(sdi_parts=(1,))  # the hair plate behind the head is painted
    painted_faces = np.nonzero(c.sdi_weight[c.mesh.faces].min(1) == 1)[0]
    assert len(painted_faces) == 12
    _, verts = turning_clip(c)
    cam = Camera.fit(96, 96, c.mesh.vertices, verts, num_frames=len(verts))
    visible_frames = 0
    with Rasterizer(96, 96) as r:
        r.set_character(c)
        for f in range(len(verts)):
            b = r.render(verts[f], cam, f)
            M = sdi_mask(b["attr"], b["alpha"])
            on_painted = np.isin(b["face_id"], painted_faces)
            np.testing.assert_array_equal(M, on_painted)  # masked where visible, nowhere else
            # every visible painted vertex (face centroid, not occluded) is masked
            cen = verts[f][c.mesh.faces[painted_faces]].mean(1)
            px, d = cam.project(cen, f)
            ij = np.rint(px).astype(int)
            vis = np.abs(b["depth"][ij[:, 1], ij[:, 0]] - d) < 1e-3
            assert M[ij[vis, 1], ij[vis, 0]].all()
            visible_frames += bool(vis.any())
            g = frame_guidance(b, np.zeros((96, 96, 3), np.uint8), cam.near, cam.far, GuidanceConfig())
            assert set(np.unique(g["mask"])) <= {0, 255}
            assert (g["mask"][~b["alpha"]] == 0).all()  # background is 0 in the PNG
    assert 0 < visible_frames < len(verts)  # hidden behind the head in the front views


def test_masked_coarse_is_c_times_one_minus_m():
    C = np.full((4, 4, 3), 200, np.uint8)
    M = np.zeros((4, 4), bool)
    M[1, 2] = True
    out = masked_coarse(C, M)
    assert (out[1, 2] == 0).all() and (out[~M] == 200).all()
    attr = np.array([[0.49, 0.5, 1.0]], np.float32)
    np.testing.assert_array_equal(sdi_mask(attr, np.array([[True, True, False]])), [[False, True, False]])


def test_depth_uint16_encoding_round_trip():
    d = np.array([[np.inf, 2.0, 3.0, 4.0]], np.float32)
    v = depth_to_uint16(d, near=2.0, far=4.0)
    assert v[0, 0] == 0 and v[0, 1] == 65535 and v[0, 3] == 1
    back = 4.0 - (v[0, 1:].astype(float) - 1) / 65534 * 2.0
    np.testing.assert_allclose(back, d[0, 1:], atol=1e-4)
