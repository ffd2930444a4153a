"""The metric networks: official key/shape manifests, local-file loading with strict checks, tiny variants,
and exact sanity expectations (identical inputs: LPIPS 0, CLIP 1, FID ~ 0; distortions move each metric)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from rig2wave.diffusion.models.clip import CLIPConfig, OpenCLIP  # noqa: E402
from rig2wave.errors import WeightsError  # noqa: E402
from rig2wave.evaluation.deep import DeepConfig, DeepMetrics, square_crop  # noqa: E402
from rig2wave.evaluation.fid import feature_stats, fid_from_features, frechet_distance  # noqa: E402
from rig2wave.evaluation.models import (  # noqa: E402
    LPIPS,
    CLIPImageEncoder,
    FIDInceptionV3,
    InceptionConfig,
    LPIPSConfig,
    load_clip_image,
    load_inception,
    load_lpips,
    load_metric_nets,
    tiny_metric_nets,
)
from rig2wave.evaluation.models.clip_image import resize_shorter_crop  # noqa: E402
from rig2wave.evaluation.models.lpips import alexnet_trunk_shapes  # noqa: E402
from rig2wave.evaluation.models.weights import clip_config_from_state_dict, lpips_state_dict  # noqa: E402
from shared_paths import SHARED  # noqa: E402

MANIFESTS = Path(__file__).parent / "manifests"


def read_manifest(path: Path) -> list[tuple[str, tuple[int, ...]]]:
    rows = []
    for line in path.read_text().splitlines():
        if line.startswith("#") or not line.strip():
            continue
        key, shape = line.split("\t")[:2]
        rows.append((key, tuple(int(s) for s in shape.split(",")) if shape else ()))
    return rows


def meta_state(rows):
    return {k: torch.empty(s, device="meta", dtype=torch.long if k.endswith("num_batches_tracked") else torch.float32)
            for k, s in rows}


def shapes(model) -> list[tuple[str, tuple[int, ...]]]:
    return [(k, tuple(v.shape)) for k, v in model.state_dict().items()]


# ------------------------------------------------------------------------------------ manifests (full size)
def test_fid_inception_matches_the_pt_inception_manifest():
    with torch.device("meta"):
        model = FIDInceptionV3(InceptionConfig.full())
    assert shapes(model) == read_manifest(MANIFESTS / "pt_inception.tsv")  # 566 entries, same order
    assert sum(p.numel() for p in model.parameters()) == 23_850_960 and model.feature_dim == 2048


def test_lpips_matches_the_alexnet_and_alex_pth_manifests():
    with torch.device("meta"):
        model = LPIPS(LPIPSConfig.full())
    trunk = read_manifest(MANIFESTS / "alexnet_trunk.tsv")
    heads = read_manifest(MANIFESTS / "lpips_alex_heads.tsv")
    assert list(alexnet_trunk_shapes(LPIPSConfig.full()).items()) == trunk
    own = shapes(model)
    assert [(k[len("net."):], s) for k, s in own if k.startswith("net.")] == [r for r in trunk if r[0].startswith("features.")]
    assert [r for r in own if r[0].startswith("lin")] == heads
    assert sum(int(np.prod(s)) for _, s in trunk) == 61_100_840  # torchvision's documented AlexNet size


def test_official_layouts_pass_the_loader_checks_on_the_meta_device():
    """Manifest-shaped stand-ins for the user's files pass the same checks the loaders run."""
    from rig2wave.diffusion.weights import check_state_dict

    cfg = LPIPSConfig.full()
    state = lpips_state_dict(meta_state(read_manifest(MANIFESTS / "lpips_alex_heads.tsv")),
                             meta_state(read_manifest(MANIFESTS / "alexnet_trunk.tsv")), cfg, "alexnet.pth")
    with torch.device("meta"):
        check_state_dict(LPIPS(cfg), state, "alex.pth", "LPIPS", "fix")
        inc = FIDInceptionV3()
    rows = read_manifest(MANIFESTS / "pt_inception.tsv")
    check_state_dict(inc, meta_state(rows), "pt_inception.pth", "FID Inception", "fix")


@pytest.fixture(scope="module")
def openclip_rows():
    path = SHARED / "interfaces" / "openclip_vith14.tsv"
    if not path.is_file():
        pytest.skip("../shared/interfaces is not present")
    return read_manifest(path)


def test_clip_image_encoder_is_the_visual_part_of_the_openclip_manifest(openclip_rows):
    with torch.device("meta"):
        enc = CLIPImageEncoder(CLIPConfig.full())
    assert shapes(enc) == [r for r in openclip_rows if r[0].startswith("visual.")]
    cfg = clip_config_from_state_dict(meta_state(openclip_rows), "open_clip_pytorch_model.bin")
    assert cfg == CLIPConfig.full()  # heads 16 (head width 80), GELU, 224 px, patch 14


# ----------------------------------------------------------------------------------- loading local files
@pytest.fixture(scope="module")
def nets():
    return tiny_metric_nets(seed=0)


def _save_official(tmp: Path, nets) -> Path:
    """The tiny networks saved in the official files' layouts, under the official names."""
    lp = nets.lpips.state_dict()
    trunk = {k[len("net."):]: v for k, v in lp.items() if k.startswith("net.")}
    for k, s in alexnet_trunk_shapes(nets.lpips.cfg).items():
        if k.startswith("classifier."):
            trunk[k] = torch.zeros(s)
    torch.save(trunk, tmp / "alexnet-owt-7be5be79.pth")
    torch.save({k: v for k, v in lp.items() if k.startswith("lin")}, tmp / "alex.pth")
    inc = {k: v for k, v in nets.inception.state_dict().items() if not k.endswith("num_batches_tracked")}
    torch.save(inc, tmp / "pt_inception-2015-12-05-6726825d.pth")  # as an old file without the counters
    with torch.random.fork_rng():
        torch.manual_seed(0)
        full = OpenCLIP(nets.clip.cfg).state_dict()
    full.update(nets.clip.state_dict())
    torch.save({"state_dict": {f"module.{k}": v for k, v in full.items()}}, tmp / "open_clip_pytorch_model.bin")
    return tmp


def test_tiny_networks_round_trip_through_the_official_file_layouts(tmp_path, nets):
    d = _save_official(tmp_path, nets)
    x = torch.from_numpy(np.random.default_rng(0).integers(0, 256, (2, 3, 40, 36), dtype=np.uint8))
    xf = x.float() / 127.5 - 1
    lp = load_lpips(d / "alex.pth", d / "alexnet-owt-7be5be79.pth", LPIPSConfig.tiny())
    assert torch.equal(lp(xf, xf.flip(0)), nets.lpips(xf, xf.flip(0)))
    inc = load_inception(d / "pt_inception-2015-12-05-6726825d.pth", InceptionConfig.tiny())
    assert torch.equal(inc(x.float() / 255), nets.inception(x.float() / 255))
    clip = load_clip_image(d / "open_clip_pytorch_model.bin", CLIPConfig.tiny())
    assert torch.equal(clip(x), nets.clip(x))
    with pytest.raises(WeightsError, match="OpenCLIP ViT"):  # the tiny file is not ViT-H-14
        load_clip_image(d / "open_clip_pytorch_model.bin", CLIPConfig.full())


def test_wrong_or_missing_files_are_one_line_errors(tmp_path, nets):
    d = _save_official(tmp_path, nets)
    with pytest.raises(WeightsError) as e:  # the tiny files are not the full-size networks
        load_metric_nets(d, ["fid"])
    msg = str(e.value)
    assert "\n" not in msg and "pt_inception-2015-12-05-6726825d.pth" in msg and "wrong shape" in msg
    with pytest.raises(WeightsError, match="lin0.model.1.weight"):  # heads of another trunk (vgg: 64,128,...)
        torch.save({f"lin{i}.model.1.weight": torch.zeros(1, c, 1, 1) for i, c in enumerate((64, 128, 256, 512, 512))},
                   d / "vgg.pth")
        load_lpips(d / "vgg.pth", d / "alexnet-owt-7be5be79.pth", LPIPSConfig.tiny())
    torch.save({"features.0.weight": torch.zeros(1)}, d / "bad_trunk.pth")
    with pytest.raises(WeightsError, match="not torchvision's AlexNet"):
        load_lpips(d / "alex.pth", d / "bad_trunk.pth", LPIPSConfig.tiny())
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(WeightsError) as e:
        load_metric_nets(empty, ["lpips", "fid", "clip"])
    msg = str(e.value)
    for name in ("alex.pth", "alexnet-owt-7be5be79.pth", "pt_inception-2015-12-05-6726825d.pth",
                 "open_clip_pytorch_model.bin"):
        assert name in msg
    assert "\n" not in msg


# ------------------------------------------------------------------------------------- sanity, exact
def _clip_frames(n=4, h=48, w=40, seed=0):
    import cv2

    rng = np.random.default_rng(seed)
    return np.stack([cv2.GaussianBlur(rng.integers(0, 256, (h, w, 3)).astype(np.uint8), (0, 0), 1.5)
                     for _ in range(n)])


def _noisy(frames, sigma, seed=1):
    rng = np.random.default_rng(seed)
    return np.clip(frames + rng.normal(0, sigma, frames.shape), 0, 255).astype(np.uint8)


def test_identical_inputs_give_lpips_0_clip_1_fid_0(nets):
    dm = DeepMetrics(nets, DeepConfig(batch_size=3))
    f = _clip_frames(6)
    d, dm_masked = dm.lpips(f, f, np.ones(f.shape[:3], bool))
    assert np.all(d == 0.0) and np.all(dm_masked == 0.0)  # exactly: (y - y)^2 = 0
    e = dm.clip(f)
    assert np.allclose((e * e).sum(1), 1.0, atol=1e-6)
    feats = dm.inception(f)
    fid = fid_from_features(feats, feats)
    tr = np.trace(feature_stats(feats)[1])
    assert abs(fid) <= 1e-5 * 2 * tr  # stated tolerance: |FID| <= 1e-5 (Tr S1 + Tr S2) (sqrtm round-off)


def test_lpips_equals_equation_1_computed_by_hand(nets):
    """d = sum_l mean_hw w_l . (y0 - y1)^2 with y = f / (||f|| + 1e-10), f from the scaled input, by hand."""
    import torch.nn.functional as F

    lp = nets.lpips
    f = _clip_frames(2)
    x0 = torch.from_numpy(f).permute(0, 3, 1, 2).float() / 127.5 - 1
    x1 = torch.from_numpy(_noisy(f, 30)).permute(0, 3, 1, 2).float() / 127.5 - 1
    shift = torch.tensor([-.030, -.088, -.188]).view(1, 3, 1, 1)
    scale = torch.tensor([.458, .448, .450]).view(1, 3, 1, 1)
    convs = [lp.net.features[i] for i in (0, 3, 6, 8, 10)]

    def taps(x):
        x = (x - shift) / scale
        out = []
        for i, c in enumerate(convs):
            if i in (1, 2):
                x = F.max_pool2d(x, 3, 2)
            x = F.relu(F.conv2d(x, c.weight, c.bias, stride=c.stride, padding=c.padding))
            out.append(x)
        return out

    want = 0
    for a, b, lin in zip(taps(x0), taps(x1), lp.lins):
        a = a / (a.pow(2).sum(1, keepdim=True).sqrt() + 1e-10)
        b = b / (b.pow(2).sum(1, keepdim=True).sqrt() + 1e-10)
        want = want + ((a - b) ** 2 * lin.model[1].weight).sum(1).mean(dim=(1, 2))
    with torch.no_grad():
        got = lp(x0, x1)
    assert torch.allclose(got, want, rtol=1e-5, atol=1e-7)
    assert torch.allclose(lp(x1, x0), got, rtol=1e-6)  # symmetric


def test_frechet_distance_exact_cases():
    mu1, mu2 = np.array([0.0, 1.0, 2.0]), np.array([1.0, 1.0, 0.0])
    a, b = np.array([1.0, 4.0, 9.0]), np.array([4.0, 1.0, 9.0])
    # diagonal Gaussians: |dmu|^2 + sum (sqrt a - sqrt b)^2
    assert frechet_distance(mu1, np.diag(a), mu2, np.diag(b)) == pytest.approx(5.0 + 1.0 + 1.0 + 0.0, abs=1e-9)
    x = np.random.default_rng(0).normal(size=(50, 8))
    c = np.arange(8) * 0.1
    assert fid_from_features(x, x + c) == pytest.approx(float(c @ c), abs=1e-8)  # a shift: |c|^2
    ref = x[:1]  # one reference image: covariance 0 -> |mu - f|^2 + Tr(S)
    mu, s = feature_stats(x)
    assert fid_from_features(x, ref) == pytest.approx(float((mu - ref[0]) @ (mu - ref[0]) + np.trace(s)), rel=1e-9)


def test_a_known_distortion_moves_each_metric_the_right_way(nets):
    dm = DeepMetrics(nets, DeepConfig(batch_size=4))
    f = _clip_frames(8)
    lp, cs, fd = [], [], []
    feats = dm.inception(f)
    e = dm.clip(f)
    for sigma in (8, 24, 64):
        g = _noisy(f, sigma)
        lp.append(float(dm.lpips(g, f)[0].mean()))
        cs.append(float((dm.clip(g) * e).sum(1).mean()))
        fd.append(fid_from_features(dm.inception(g), feats))
    assert 0 < lp[0] < lp[1] < lp[2]
    assert 1 > cs[0] > cs[1] > cs[2]
    assert 0 < fd[0] < fd[1] < fd[2]


def test_masked_variants_ignore_what_is_outside_the_mask(nets):
    dm = DeepMetrics(nets, DeepConfig())
    f = _clip_frames(2, 64, 64)
    g = f.copy()
    g[:, :, :20] = 255 - g[:, :, :20]  # damage the left columns only
    mask = np.zeros(f.shape[:3], bool)
    mask[:, 8:56, 44:60] = True
    whole, masked = dm.lpips(g, f, mask)
    assert np.all(whole > 0) and np.all(masked < 0.2 * whole)  # far from the damage (the map is blurred by pooling)
    # CLIP crops: outside the mask nothing counts, so a changed background leaves the masked embedding as it is
    h = f.copy()
    h[~mask] = 0
    assert np.allclose(dm.clip(h, mask), dm.clip(f, mask), atol=1e-6)
    crop = square_crop(f[0], mask[0])
    assert crop.shape == (53, 53, 3) and (crop[0] == 255).all()  # 48 px box x 1.1, white padding


def test_open_clip_resize_rule_and_center_crop():
    x = torch.arange(300 * 200, dtype=torch.float32).view(1, 1, 300, 200).expand(1, 3, 300, 200) % 256
    y = resize_shorter_crop(x, 224)
    assert y.shape == (1, 3, 224, 224)
    sq = torch.full((1, 3, 224, 224), 7.0)
    assert torch.equal(resize_shorter_crop(sq, 224), sq)  # already the size: untouched


def test_batch_size_and_bf16_give_the_same_figures(nets):
    f = _clip_frames(5)
    g = _noisy(f, 30)
    mask = np.ones(f.shape[:3], bool)
    one = DeepMetrics(nets, DeepConfig(batch_size=1))
    a = np.concatenate([one.lpips(g[i:i + 1], f[i:i + 1])[0] for i in range(5)])
    b = DeepMetrics(nets, DeepConfig(batch_size=5)).lpips(g, f)[0]
    assert np.allclose(a, b, rtol=1e-5)
    half = DeepMetrics(tiny_metric_nets(seed=0), DeepConfig(dtype="bf16"))
    lb, lbm = half.lpips(g, f, mask)
    assert np.allclose(lb, b, rtol=0.1) and half.lpips(f, f)[0].max() == 0.0
    for got, want in ((half.clip(f), one.clip(f)), (half.inception(f), one.inception(f))):
        assert np.linalg.norm(got - want) <= 0.05 * np.linalg.norm(want)  # bf16: ~3 significant digits


def test_another_openclip_vit_loads_by_path_with_its_config_read_from_the_file(tmp_path):
    cfg = CLIPConfig(embed_dim=24, image_size=32, patch_size=8, vision_width=128, vision_layers=2, vision_heads=2,
                     text_width=64, text_layers=1, text_heads=1, context_length=8, vocab_size=40, sot_id=38, eot_id=39)
    with torch.random.fork_rng():
        torch.manual_seed(3)
        model = OpenCLIP(cfg)
    from safetensors.torch import save_file

    save_file({k: v.contiguous() for k, v in model.state_dict().items()}, str(tmp_path / "other.safetensors"))
    enc = load_clip_image(tmp_path / "other.safetensors")
    assert enc.cfg == cfg  # widths, depths, heads (width / 64), patch, image size, vocabulary read from shapes
    x = torch.from_numpy(np.random.default_rng(0).integers(0, 256, (2, 3, 40, 50), dtype=np.uint8))
    with torch.no_grad():
        want = model.visual(enc.preprocess(x))
    assert torch.allclose(enc(x), want / want.norm(dim=-1, keepdim=True), atol=1e-6)


def test_frames_too_small_for_alexnet_are_a_clear_error(nets):
    from rig2wave.errors import InputError

    dm = DeepMetrics(nets, DeepConfig())
    ok = np.zeros((1, 31, 40, 3), np.uint8)
    assert dm.lpips(ok, ok)[0][0] == 0.0  # 31 px: relu5 is 1x1
    with pytest.raises(InputError, match="too small for LPIPS"):
        dm.lpips(ok[:, :30], ok[:, :30])
