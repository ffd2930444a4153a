"""The SDI sampler (Algorithm 1) with fake denoisers: stages, blending, variants, costs, determinism."""

from __future__ import annotations

import pytest

torch = pytest.importorskip("torch")

from fakes import FakeDenoiser, fake_decode, make_inputs  # noqa: E402

from rig2wave.diffusion.sdi import (  # noqa: E402
    CountingModel,
    SDIConfig,
    StagePlan,
    blend_x0,
    downsample_mask,
    sample_sdi,
)
from rig2wave.config import from_dict  # noqa: E402
from rig2wave.errors import ConfigError  # noqa: E402


def run(cfg, inp=None, seed=7, on_x0=None):
    inp = inp or make_inputs()
    v, u = FakeDenoiser(0.3), FakeDenoiser(-0.2)
    res = sample_sdi(v, u, inp, cfg, torch.Generator().manual_seed(seed), fake_decode, on_x0=on_x0)
    return res, v, u, inp


def test_blend_formula_hand_made():
    x0_v = torch.ones(1, 4, 1, 2, 2)
    x0_u = torch.full((1, 4, 1, 2, 2), 3.0)
    M = torch.tensor([[0.0, 1.0], [1.0, 0.0]]).view(1, 1, 1, 2, 2)
    out = blend_x0(x0_v, x0_u, M)
    assert torch.equal(out[0, :, 0], torch.tensor([[1.0, 3.0], [3.0, 1.0]]).expand(4, 2, 2))
    assert torch.allclose(blend_x0(x0_v, x0_u, torch.full_like(M, 0.25)), torch.full_like(x0_v, 1.5))


def test_downsample_mask_is_nearest():
    m = torch.zeros(1, 1, 2, 16, 16)
    m[0, 0, 0, 0, 8] = 1.0  # sampled pixel of latent cell (0, 1)
    m[0, 0, 1, 1:8, 1:8] = 1.0  # not sampled by nearest (cell (0, 0) reads pixel (0, 0))
    d = downsample_mask(m, (2, 2))
    assert d.shape == (1, 1, 2, 2, 2)
    assert d[0, 0, 0].tolist() == [[0.0, 1.0], [0.0, 0.0]]
    assert d[0, 0, 1].sum() == 0


@pytest.mark.parametrize(
    "alpha,beta,tau2,tau1,stage1,stage2",
    [
        (0.95, 0.7, 951, 701, [951], [901, 851, 801, 751, 701]),
        (0.8, 0.6, 801, 601, [951, 901, 851, 801], [751, 701, 651, 601]),
        (0.95, 0.5, 951, 501, [951], list(range(901, 500, -50))),
        (0.7, 0.5, 701, 501, list(range(951, 700, -50)), [651, 601, 551, 501]),
        (1.0, 0.0, 1, 1, [], list(range(951, 0, -50))[:-1] + [1]),
    ],
)
def test_stage_boundaries(alpha, beta, tau2, tau1, stage1, stage2):
    cfg = SDIConfig(alpha=alpha, beta=beta)
    plan = StagePlan.of(cfg)
    if alpha < 1.0:
        assert (plan.tau2, plan.tau1) == (tau2, tau1)
    assert plan.stage_timesteps(1) == stage1
    assert plan.stage_timesteps(2) == stage2
    # paper's reading in training-time units: stage 1 is t > alpha*1000, stage 2 alpha*1000 >= t > beta*1000
    assert all(t > alpha * 1000 for t in stage1) and all(alpha * 1000 >= t > beta * 1000 for t in stage2)
    # the sampler follows the plan: u_theta runs exactly on the stage-2 steps (twice each: CFG)
    if beta > 0:
        res, v, u, _ = run(SDIConfig(alpha=alpha, beta=beta))
        assert [c["t"] for c in u.calls] == [t for t in stage2 for _ in range(2)]
        assert res.tau2 == plan.tau2 and res.tau1 == plan.tau1


@pytest.mark.parametrize("variant", ["wo_sdi", "bld_rs", "bld_rs_rd"])
def test_u_theta_only_in_stage2(variant):
    cfg = SDIConfig(variant=variant)
    res, v, u, _ = run(cfg)
    stage2 = set(StagePlan.of(cfg).stage_timesteps(2))
    assert all(c["t"] in stage2 for c in u.calls)
    assert (len(u.calls) == 0) == (variant == "wo_sdi")


def test_bld_blends_to_the_end_with_contoured_reference():
    cfg = SDIConfig(variant="bld")
    _, v, u, inp = run(cfg)
    tau2 = StagePlan.of(cfg).tau2  # 801 for the default alpha 0.8
    assert [c["t"] for c in u.calls][::2] == [t for t in range(951, 0, -50) if t < tau2]
    assert all(c["image"] is inp.ref.image for c in v.calls + u.calls if c["cond"])


def test_reference_switching_and_stage3_inputs():
    cfg = SDIConfig()
    res, v, u, inp = run(cfg)
    plan = StagePlan.of(cfg)
    n12 = 2 * (plan.T - plan.k_beta)  # v_theta calls of stages 1-2 (CFG pairs)
    cond_v = [c for c in v.calls if c["cond"]]
    assert all(c["image"] is inp.ref_nc.image for c in cond_v[: n12 // 2])
    assert all(c["image"] is inp.ref.image for c in cond_v[n12 // 2:])
    assert all(c["image"] is inp.ref_nc.image for c in u.calls if c["cond"])
    assert all(c["image"] is None and c["coarse"] is None for c in v.calls + u.calls if not c["cond"])
    # stages 1-2 see [C(1-M), M]; stage 3 sees [C_inpainted, 0]
    M = inp.mask
    first, last = cond_v[0]["coarse"], cond_v[-1]["coarse"]
    assert torch.equal(first, torch.cat([inp.coarse * (1 - M), M], 1))
    assert torch.equal(last[:, 3:], torch.zeros_like(M))
    assert torch.equal(last[:, :3], res.C_inpainted)
    keep = (M == 0).expand_as(inp.coarse)
    assert torch.equal(res.C_inpainted[keep], inp.coarse[keep])  # keep region exactly C
    assert not torch.allclose(res.C_inpainted[~keep], inp.coarse[~keep])


def test_mask_zero_makes_sdi_equal_plain_sampling():
    inp = make_inputs(mask=torch.zeros(1, 1, 3, 16, 16))
    sdi, *_ = run(SDIConfig(variant="bld_rs_rd"), inp=inp)
    plain, *_ = run(SDIConfig(variant="wo_sdi"), inp=inp)
    alpha0, *_ = run(SDIConfig(alpha=0.0, beta=0.0), inp=inp)
    assert torch.equal(sdi.C_inpainted, inp.coarse)
    assert torch.equal(sdi.z0, plain.z0)
    assert torch.equal(alpha0.z0, plain.z0)
    # ... while a non-empty mask changes the result
    other, *_ = run(SDIConfig(variant="bld_rs_rd"))
    ref_plain, *_ = run(SDIConfig(variant="wo_sdi"))
    assert not torch.equal(other.z0, ref_plain.z0)


@pytest.mark.parametrize("alpha,beta", [(0.95, 0.7), (0.95, 0.6), (0.95, 0.5), (0.8, 0.6), (0.7, 0.5)])
def test_forward_counts_match_theory(alpha, beta):
    counts = {}
    for variant in ("wo_sdi", "bld", "bld_rs", "bld_rs_rd"):
        cfg = SDIConfig(alpha=alpha, beta=beta, variant=variant)
        v, u = CountingModel(FakeDenoiser(0.3)), CountingModel(FakeDenoiser(-0.2))
        res = sample_sdi(v, u, make_inputs(), cfg, torch.Generator().manual_seed(0), fake_decode)
        theory = StagePlan.of(cfg).forwards_per_branch(variant)
        assert res.forwards == {k: 2 * n for k, n in theory.items()}  # CFG: two branches
        assert v.calls + u.calls == 2 * sum(theory.values())
        assert sum(v.conditional) + sum(u.conditional) == sum(theory.values())
        counts[variant] = v.calls + u.calls
    assert counts["bld_rs_rd"] / counts["wo_sdi"] == pytest.approx(2 + alpha - 2 * beta)
    assert counts["wo_sdi"] == 40


def test_guide_scale_one_skips_unconditional_branch():
    cfg = SDIConfig(guide_scale=1.0, guide_scale_sdi=1.0)
    res, v, u, _ = run(cfg)
    assert all(c["cond"] for c in v.calls + u.calls)
    plan = StagePlan.of(cfg)
    assert sum(res.forwards.values()) == 2 * plan.T + plan.k_alpha - 2 * plan.k_beta == 32


def test_preview_callback_every_step_and_determinism():
    seen = []
    res1, *_ = run(SDIConfig(), on_x0=lambda stage, i, t, x0: seen.append((stage, i, t, tuple(x0.shape))))
    plan = StagePlan.of(SDIConfig())
    assert [s for s, *_ in seen] == ["stage1"] * 4 + ["stage2"] * 4 + ["stage3"] * 20  # alpha 0.8, beta 0.6
    assert [t for _, _, t, _ in seen[8:]] == list(plan.timesteps)
    res2, *_ = run(SDIConfig())
    res3, *_ = run(SDIConfig(), seed=8)
    assert torch.equal(res1.z0, res2.z0) and torch.equal(res1.C_inpainted, res2.C_inpainted)
    assert not torch.equal(res1.z0, res3.z0)


def test_noise_prior():
    """With a noise prior the start latent is q_sample(prior, 949, eps); without it, eps."""
    from rig2wave.diffusion.schedule import DDIMSchedule
    from rig2wave.diffusion.sdi import initial_latent

    inp = make_inputs()
    s = DDIMSchedule(20)
    z_prior = initial_latent(inp, SDIConfig(), s, torch.Generator().manual_seed(3))
    z_noise = initial_latent(inp, SDIConfig(noise_prior_t=None), s, torch.Generator().manual_seed(3))
    assert torch.allclose(z_prior, s.q_sample(inp.prior, 949, z_noise))
    g = torch.Generator().manual_seed(3)
    eps = torch.randn(inp.latent_shape, generator=g)
    off = torch.randn(inp.latent_shape[:3] + (1, 1), generator=g)
    assert torch.equal(z_noise, eps + 0.1 * off)


def test_config_validation():
    with pytest.raises(ConfigError, match="no SDI step"):
        SDIConfig(alpha=0.6, beta=0.7).validate()
    with pytest.raises(ConfigError, match="variant"):
        SDIConfig(variant="blend").validate()
    with pytest.raises(ConfigError, match="unknown key"):
        from_dict(SDIConfig, {"alpah": 0.9})
    SDIConfig(alpha=0.0, beta=0.7).validate()  # alpha = 0: plain sampling, beta unused
    assert SDIConfig(alpha=0.0).resolved_variant == "wo_sdi"
    assert (SDIConfig().alpha, SDIConfig().beta) == (0.8, 0.6)  # the released configs/inference.yaml


@pytest.mark.parametrize("alpha,beta", [(0.6, 0.7), (0.7, 0.7), (0.72, 0.7)])
def test_sample_sdi_validates_its_own_config(alpha, beta):
    """Called directly (not via the CLI) with alpha <= beta (or no whole step between them), sample_sdi
    raises the CLI's ConfigError before any UNet call instead of running an incoherent schedule."""
    v, u = CountingModel(FakeDenoiser(0.3)), CountingModel(FakeDenoiser(-0.2))
    with pytest.raises(ConfigError, match="no SDI step") as err:
        sample_sdi(v, u, make_inputs(), SDIConfig(alpha=alpha, beta=beta), torch.Generator().manual_seed(0), fake_decode)
    with pytest.raises(ConfigError) as cli_err:
        SDIConfig(alpha=alpha, beta=beta).validate()
    assert str(err.value) == str(cli_err.value)
    assert v.calls == u.calls == 0
    with pytest.raises(ConfigError, match="finite"):
        sample_sdi(v, u, make_inputs(), SDIConfig(alpha=float("nan")), torch.Generator(), fake_decode)
