"""Hair Layering Modeling on the bundled example (long hair framing the face)."""

import numpy as np
import pytest
from scipy import ndimage

from rig2wave.io.files import read_image, read_mask
from rig2wave.reconstruct import ReconstructConfig, reconstruct
from rig2wave.reconstruct.hlm import back_hair_mask
from rig2wave.reconstruct.surface import edge_manifold_report, face_components, signed_volume

from helpers import front_silhouette, iou, make_drawing, winding_number

CFG = ReconstructConfig(grid_resolution=96)


@pytest.fixture(scope="module")
def example():
    from rig2wave.assets import example_paths

    p = example_paths()
    rgba = read_image(p["drawing"], "RGBA")
    mask = rgba[..., 3] > 127
    return make_drawing(mask, np.ascontiguousarray(rgba[..., :3]), hair_front=read_mask(p["hair_front"]),
                        sdi_front=read_mask(p["sdi_front"]), sdi_back=read_mask(p["sdi_back"]))


@pytest.fixture(scope="module")
def rec(example):
    return reconstruct(example, CFG)


def layer_faces(mesh, part):
    return mesh.faces[mesh.part[mesh.faces[:, 0]] == part]


def test_layers_are_separate_closed_meshes(rec):
    m = rec.mesh
    assert set(np.unique(m.part)) == {0, 1}
    n, label = face_components(m.faces, m.num_vertices)
    for c in range(n):
        verts = label == c
        if not verts.any():
            continue
        assert len(np.unique(m.part[verts])) == 1  # no component mixes hair and body
    for part in (0, 1):
        f = layer_faces(m, part)
        assert edge_manifold_report(f) == {"boundary_edges": 0, "nonmanifold_edges": 0, "same_direction_edges": 0}
        assert signed_volume(m.vertices, f) > 0
    # body vertices first, then hair
    assert np.all(np.diff(m.part.astype(int)) >= 0)


def test_silhouettes(rec, example):
    m = rec.mesh
    mask, hair = example.mask, example.hair_front
    assert iou(front_silhouette(m, rec.framing), mask) >= 0.97
    body = front_silhouette(m, rec.framing, layer_faces(m, 0))
    hair_sil = front_silhouette(m, rec.framing, layer_faces(m, 1))
    assert (hair_sil & ~mask).sum() <= 0.01 * hair_sil.sum()
    # hair visible in front of nothing but background is covered by the hair layer
    exposed = hair & ~body
    assert (exposed & hair_sil).sum() >= 0.95 * exposed.sum()


def test_body_is_completed_under_the_hair(rec, example):
    m = rec.mesh
    body = front_silhouette(m, rec.framing, layer_faces(m, 0))
    assert np.array_equal(ndimage.binary_fill_holes(body), body)  # lifting the hair shows no hole
    visible_body = example.mask & ~example.hair_front
    assert (visible_body & ~body).sum() <= 0.01 * visible_body.sum()
    # The head continues under the hair: a good part of the hair pixels over the head has body behind.
    ys, xs = np.nonzero(example.hair_front)
    head = example.hair_front & (np.arange(example.mask.shape[0])[:, None] < ys.min() + 80)
    assert (body & head).sum() >= 0.4 * head.sum()


def test_hair_lies_outside_the_body(rec):
    m = rec.mesh
    body_f = layer_faces(m, 0)
    hair_v = np.nonzero(m.part == 1)[0][::97]
    w = winding_number(m.vertices, body_f, m.vertices[hair_v].astype(np.float64))
    assert np.all(w < 0.5)


def test_derived_right_view_puts_hair_behind_the_head(rec, example):
    """Face pixels (body framed by the hair) carry hair only behind the mid-plane, z < 0."""
    m = rec.mesh
    face = ndimage.binary_erosion(example.mask & ~example.hair_front & back_hair_mask(example.hair_front),
                                  iterations=4)
    px = np.round(rec.framing.to_pixels(m.vertices)).astype(int)
    on_face = (m.part == 1) & face[np.clip(px[:, 1], 0, 511), np.clip(px[:, 0], 0, 511)]
    assert on_face.sum() > 100
    assert np.all(m.vertices[on_face, 2] < 0)


def test_given_right_view_uses_wonder3d_columns(example):
    """A right-view hair mask covering only columns left of the origin (Wonder3D's right
    camera on +X: column = origin_x - z / metres_per_px, so these columns are z > 0) puts the
    face-region hair in front of the mid-plane."""
    H, W = example.mask.shape
    probe = reconstruct(make_drawing(example.mask), CFG)
    ox = probe.framing.origin_px[0]
    right = np.zeros((H, W), bool)
    right[:, : int(ox) - 2] = True
    d = make_drawing(example.mask, example.image, hair_front=example.hair_front, hair_right=right)
    m = reconstruct(d, CFG).mesh
    face = ndimage.binary_erosion(example.mask & ~example.hair_front & back_hair_mask(example.hair_front),
                                  iterations=4)
    px = np.round(probe.framing.to_pixels(m.vertices)).astype(int)
    on_face = (m.part == 1) & face[np.clip(px[:, 1], 0, H - 1), np.clip(px[:, 0], 0, W - 1)]
    assert on_face.sum() > 50
    assert np.mean(m.vertices[on_face, 2] > 0) > 0.95


def test_no_hair_mask_gives_body_only(example):
    rec = reconstruct(make_drawing(example.mask, example.image), CFG)
    assert np.all(rec.mesh.part == 0)


def test_sdi_weights_in_range(rec):
    w = rec.sdi_weight
    assert w.shape == (rec.mesh.num_vertices,) and w.dtype == np.float32
    assert w.min() >= 0 and w.max() <= 1 and 0 < w.mean() < 1


def test_back_texture_has_hair_where_the_face_was(rec, example):
    face = example.mask & ~example.hair_front & back_hair_mask(example.hair_front)
    face = ndimage.binary_erosion(face, iterations=6)
    hair_colour = np.median(example.image[ndimage.binary_erosion(example.hair_front, iterations=4)], axis=0)
    back = rec.texture_back[face].astype(float)
    assert np.median(np.abs(back - hair_colour).sum(axis=1)) < 40
    hair_core = ndimage.binary_erosion(example.hair_front, iterations=4)
    hair_core &= np.linalg.norm(example.image.astype(float) - hair_colour, axis=-1) < 60  # hair-coloured pixels
    assert np.array_equal(rec.texture_back[hair_core], example.image[hair_core])


def test_head_ellipse_from_joints_spans_head_to_head_top():
    from rig2wave.reconstruct.hlm import head_ellipse

    j = {"head": np.array([50.0, 80.0]), "head_top": np.array([50.0, 20.0])}
    e = head_ellipse((100, 100), j, np.zeros((100, 100), bool), np.zeros((100, 100), bool))
    ys, xs = np.nonzero(e)
    assert abs(ys.min() - 20) <= 1 and abs(ys.max() - 80) <= 1
    assert abs((xs.max() - xs.min()) - 0.8 * 60) <= 2


def test_deterministic_and_hair_covering_everything_is_refused(example):
    a = reconstruct(example, ReconstructConfig(grid_resolution=48))
    b = reconstruct(example, ReconstructConfig(grid_resolution=48))
    assert np.array_equal(a.mesh.vertices, b.mesh.vertices) and np.array_equal(a.mesh.faces, b.mesh.faces)
    from rig2wave.errors import InputError

    with pytest.raises(InputError, match="whole character"):
        reconstruct(make_drawing(example.mask, hair_front=example.mask), CFG)


def test_hair_below_the_chin_hangs_behind_the_back_attached_to_the_head(rec, example):
    """Below the chin the hair is a thin sheet behind the body (strands drawn beside the torso do
    not become blocks in front of its sides), and one closed piece with the hair on the head."""
    from rig2wave.domain import CHARACTER_HEIGHT_M
    from rig2wave.reconstruct.hlm import chin_row

    m = rec.mesh
    hair_f = layer_faces(m, 1)
    n, label = face_components(hair_f, m.num_vertices)
    assert len(np.unique(label[np.unique(hair_f)])) == 1
    y_chin = chin_row({}, example.hair_front, example.mask & ~example.hair_front)
    px = rec.framing.to_pixels(m.vertices[:, :2])
    tau = CFG.hair_thickness * CHARACTER_HEIGHT_M
    bands = 0
    for y0 in np.arange(y_chin + 8, px[m.part == 1, 1].max(), 8.0):
        band = (px[:, 1] >= y0) & (px[:, 1] < y0 + 8)
        hair, body = band & (m.part == 1), band & (m.part == 0)
        if hair.sum() < 10:
            continue
        bands += 1
        z = m.vertices[:, 2]
        assert z[hair].max() < -0.8 * z[body].max(), y0  # behind the back of the body's thickest point
        assert np.ptp(z[hair]) < 2.0 * tau, y0  # a sheet
    assert bands >= 10


def test_body_under_strands_beside_the_torso_but_not_under_a_braid_over_the_chest():
    """Below the chin, strands hanging beside the torso (reaching the background) get no body
    under them; a braid down the chest keeps the body under it, even where it passes the skirt."""
    from rig2wave.assets import example_paths
    from rig2wave.assets import make_example as mk
    from rig2wave.drawing.joints import read_char_cfg
    from rig2wave.reconstruct.hlm import complete_body

    ex = mk.render_example()
    J = read_char_cfg(example_paths()["joints"], ex.mask.shape, mask=ex.mask, hair=ex.hair_front)
    hair, mask = ex.hair_front.copy(), ex.mask.copy()
    hair[180:420, 236:250] = mask[180:420, 236:250] = True  # down to between the legs (background)
    body = complete_body(mask, hair, J, 14, 16)
    assert body[200:300, 238:248].all()
    strand = ex.hair_front[240:285, 175:205]
    assert strand.sum() > 100 and not (body[240:285, 175:205] & strand).any()
