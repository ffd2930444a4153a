import numpy as np

from rig2wave.training.augment import AugmentConfig, apply_transform, sample_transform
from rig2wave.training.masks import MaskConfig, random_polygon_mask, sample_mask, square_mask


def test_square_mask_same_every_frame(rng):
    m = square_mask(3, 40, 30, rng, MaskConfig())
    assert m.shape == (3, 40, 30) and m.any()
    assert (m == m[0]).all()
    ys, xs = np.nonzero(m[0])
    assert ys.max() - ys.min() == xs.max() - xs.min()  # a square


def test_random_polygon_moves(rng):
    cfg = MaskConfig(polygon_speed_px=(3.0, 3.0))
    m = random_polygon_mask(6, 64, 64, rng, cfg)
    assert m.any(axis=(1, 2)).all()
    c0 = np.argwhere(m[0]).mean(0)
    c5 = np.argwhere(m[5]).mean(0)
    assert np.linalg.norm(c5 - c0) > 5


def test_mixture_frequencies_and_background():
    rng = np.random.default_rng(0)
    sil = np.zeros((4, 32, 32), bool)
    sil[:, 8:24, 8:24] = True
    sdi = np.zeros_like(sil)
    sdi[:, 8:12, 8:24] = True
    kinds = []
    for _ in range(600):
        m, k = sample_mask(sil, sdi, rng)
        kinds.append(k)
        assert m[~sil].all()  # background is always regenerated
    counts = {k: kinds.count(k) / len(kinds) for k in ("square", "org", "random")}
    assert abs(counts["org"] - 4 / 6) < 0.06 and abs(counts["square"] - 1 / 6) < 0.05


def test_no_sdi_excludes_org(rng):
    sil = np.ones((2, 16, 16), bool)
    for _ in range(50):
        _, k = sample_mask(sil, None, rng)
        assert k != "org"


def test_unmasked_head_frames(rng):
    sil = np.ones((8, 16, 16), bool)
    cfg = MaskConfig(p_unmasked_head=1.0, weights=(1, 0, 0), square_frac=(0.5, 0.5))
    m, _ = sample_mask(sil, None, rng, cfg)
    assert not m[0].any()  # at least the first frame has no mask


def test_identity_like_transform_keeps_image():
    cfg = AugmentConfig(size=(20, 30), scale=(1.0, 1.0), ratio=(20 / 30, 20 / 30), p_rotate=0.0, p_flip=0.0)
    img = np.random.default_rng(0).integers(0, 255, (2, 30, 20, 3), dtype=np.uint8)
    tf = sample_transform((30, 20), np.random.default_rng(1), cfg)
    out = apply_transform(img, tf, cfg, "image")
    np.testing.assert_array_equal(out, img)


def test_vertical_flip_and_mask_nearest():
    cfg = AugmentConfig(size=(10, 10), scale=(1.0, 1.0), ratio=(1.0, 1.0), p_rotate=0.0, p_flip=1.0)
    m = np.zeros((1, 10, 10), bool)
    m[0, 0, :] = True
    tf = sample_transform((10, 10), np.random.default_rng(0), cfg)
    out = apply_transform(m, tf, cfg, "mask")
    assert out.dtype == bool and out[0, 9].all() and out.sum() == 10
