"""Secondary Dynamics Injection (paper, Sec. "Secondary Dynamics Injection"; supplement, Algorithm 1).

One window of frames is sampled with the domain-adapted model v_theta and, for the SDI steps, the native
UniAnimate model u_theta. Both are denoisers ``model(x, t, **conditions) -> v`` (v-prediction) with the
UNet forward interface of ../shared/interfaces/README.md: ``x`` (1, 4, F, h, w), ``t`` (1,) int64,
``image`` (1, 1, 1024) CLIP embedding of the reference, ``dwpose`` (1, 3, F+1, H, W) = [P_ref, P_1..F] in
[0, 1], ``randomref`` (1, 4, F, h, w) reference latent (frame 0 is read), and for v_theta ``coarse_image``
(1, 4, F, H, W) = [C * (1 - M), M]. Classifier-free guidance: ``v = v_u + s (v_c - v_u)`` where the
unconditional branch passes no condition at all (every condition None), as the released code does.

Mask convention: M = 1 regenerate, 0 keep the coarse render (docs/conventions.md). M here is the *model*
mask; the pipeline builds it as SDI region ∪ background by default. M_down is M nearest-downsampled to the
latent grid (Eq. 5).

Stages, with T DDIM steps t_0 > t_1 > ... > t_{T-1} (951, 901, ..., 1 for T = 20), k_a = int(T alpha),
k_b = int(T beta), as the released code maps the thresholds (tau_2 = steps[-(k_a + 1)],
tau_1 = steps[-(k_b + 1)]; equivalently, in training-time units, stage 1 is t > alpha * 1000 and stage 2
is alpha * 1000 >= t > beta * 1000 whenever T alpha and T beta are integers):

- Stage 1, steps i < T - k_a (t >= tau_2): z0_hat = z0_hat(v_theta; I_nc, [C(1-M), M]).
- Stage 2, steps T - k_a <= i < T - k_b (tau_2 > t >= tau_1): blend the clean estimates (Eq. 5)
  z0_blend = (1 - M_down) z0_hat(v_theta; I_nc, [C(1-M), M]) + M_down z0_hat(u_theta; I_nc);
  one trajectory: the DDIM step re-derives eps from (z_t, z0_blend) — Algorithm 1 writes two trajectories
  that are both reset to the blend each step, which is the same thing.
- At tau_1 (the last stage-2 step, no DDIM update): decode z0_blend, Poisson-blend it into C with keep
  region 1 - M (:mod:`rig2wave.diffusion.poisson`): C_inpainted; the mask channel becomes all zeros.
  ``poisson="keep-coarse"`` (default) keeps C exactly on the keep region; ``"seamless-clone"`` is the
  released ``cv2.seamlessClone(C -> D, mask 1 - M)``, which gives the keep region C's gradients on D's
  boundary values.
- Stage 3: re-denoise all T steps from the *same* initial latent z_T with v_theta; I_ref (with contours),
  [C_inpainted, 0].

CFG scales: stages 1-2 use ``guide_scale_sdi`` (the released code hard-codes 1.5), stage 3 and plain
sampling use ``guide_scale`` (2.5). Initial latent: z_T = q_sample(E(C), noise_prior_t, eps) with
eps = N(0, 1) + offset_noise * N(0, 1) per frame and channel ("noise prior" of the released code, which
noises to t = 949 although the first DDIM step is t = 951; kept as is).

Variants (the paper's SDI ablation, Sec. "Ablation on Key Components of SDI"):

- ``wo_sdi``: v_theta alone on I_ref and [C(1-M), M] for all T steps (also what alpha = 0 gives).
- ``bld``: stage 1 with v_theta, then blending with u_theta for every step t < tau_2 down to the end; both
  models always on I_ref (no reference switching, no re-denoising).
- ``bld_rs``: stages 1-2 on I_nc exactly as the full method; after tau_1 the *same* trajectory continues
  with v_theta alone on I_ref and [C(1-M), M] (reference switched, blending ended, no re-denoising).
- ``bld_rs_rd`` (default, the paper's method): stages 1-2, Poisson inpainting, stage 3 as above.

In ``bld`` and ``bld_rs`` the steps after tau_1 use ``guide_scale`` (stage-3 scale). The paper describes
these ablations in words only; the readings above are ours (the released code implements only the full
method and alpha = 0).

Cost in UNet forward passes per CFG branch (T steps; exact for integer T alpha, T beta):
wo_sdi T; bld T + k_a; bld_rs T + k_a - k_b; bld_rs_rd (T - k_a) + 2 (k_a - k_b) + T = 2T + k_a - 2 k_b,
i.e. SDI costs (2 + alpha - 2 beta) times plain sampling (1.55x for alpha 0.95, beta 0.7), plus one VAE
decode and one Poisson blend at tau_1.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field
from typing import Any, Callable, Protocol

import numpy as np

from rig2wave.config import check_range, validate
from rig2wave.diffusion.poisson import POISSON_MODES, poisson_blend_frames, seamless_clone_frames
from rig2wave.diffusion.schedule import NUM_TRAIN_TIMESTEPS, DDIMSchedule
from rig2wave.errors import ConfigError, require

torch = require("torch", "diffusion")

VARIANTS = ("wo_sdi", "bld", "bld_rs", "bld_rs_rd")


class Denoiser(Protocol):
    def __call__(self, x: "torch.Tensor", t: "torch.Tensor", **conditions: Any) -> "torch.Tensor": ...


@dataclass
class SDIConfig:
    """Sampler settings (defaults: the released code's configs/inference.yaml and constants).

    alpha/beta default to the released 0.8/0.6 (inside the paper's recommended ranges [0.7, 0.95] and
    [0.5, 0.7]; the paper reports artifacts near alpha = 0.95).
    """

    alpha: float = 0.8  # tau_2 = alpha * T: start of the injection
    beta: float = 0.6  # tau_1 = beta * T: end of the injection
    steps: int = 20  # DDIM steps T
    guide_scale_sdi: float = 1.5  # CFG scale of stages 1-2
    guide_scale: float = 2.5  # CFG scale of stage 3 and of plain (w/o SDI) sampling
    noise_prior_t: int | None = 949  # timestep the coarse latent is noised to; None: pure noise
    offset_noise: float = 0.1  # per-frame per-channel constant noise strength
    variant: str = "bld_rs_rd"  # one of VARIANTS
    poisson: str = "keep-coarse"  # tau_1 inpainting: "keep-coarse" (ours) or "seamless-clone" (released cv2)

    def validate(self) -> None:
        check_range("sdi", "alpha", self.alpha, 0.0, 1.0)
        check_range("sdi", "beta", self.beta, 0.0, 1.0)
        check_range("sdi", "guide_scale_sdi", self.guide_scale_sdi, 0.0)
        check_range("sdi", "guide_scale", self.guide_scale, 0.0)
        check_range("sdi", "offset_noise", self.offset_noise, 0.0)
        if self.noise_prior_t is not None:
            check_range("sdi", "noise_prior_t", self.noise_prior_t, 0, NUM_TRAIN_TIMESTEPS - 2)
        if self.variant not in VARIANTS:
            raise ConfigError(f"sdi.variant = {self.variant!r} is not one of {list(VARIANTS)}")
        if self.poisson not in POISSON_MODES:
            raise ConfigError(f"sdi.poisson = {self.poisson!r} is not one of {list(POISSON_MODES)}")
        DDIMSchedule(self.steps)  # checks steps
        if self.resolved_variant != "wo_sdi":
            plan = StagePlan.of(self)
            if plan.k_alpha <= plan.k_beta:
                raise ConfigError(
                    f"sdi: alpha = {self.alpha} and beta = {self.beta} give no SDI step with {self.steps} steps "
                    f"(int(T*alpha) = {plan.k_alpha} <= int(T*beta) = {plan.k_beta}); use alpha > beta + 1/T, "
                    f"or alpha = 0 / variant 'wo_sdi' for plain sampling"
                )

    @property
    def resolved_variant(self) -> str:
        """``wo_sdi`` when alpha == 0 (plain sampling), else ``variant``."""
        return "wo_sdi" if self.alpha == 0 else self.variant


@dataclass(frozen=True)
class StagePlan:
    """Which DDIM step belongs to which stage (see the module docstring)."""

    timesteps: tuple[int, ...]
    k_alpha: int  # int(T * alpha)
    k_beta: int  # int(T * beta)

    @classmethod
    def of(cls, cfg: SDIConfig) -> "StagePlan":
        T = cfg.steps
        return cls(DDIMSchedule(T).timesteps, int(T * cfg.alpha), int(T * cfg.beta))

    @property
    def T(self) -> int:
        return len(self.timesteps)

    @property
    def tau2(self) -> int:
        """Timestep of the last stage-1 step (released code: ``steps[-(int(T*alpha)+1)]``)."""
        return self.timesteps[-(self.k_alpha + 1)]

    @property
    def tau1(self) -> int:
        """Timestep of the last stage-2 step, where the blended estimate is decoded."""
        return self.timesteps[-(self.k_beta + 1)]

    def stage(self, i: int) -> int:
        """1, 2 or 3 (3: after tau_1) for step index ``i``."""
        if i < self.T - self.k_alpha:
            return 1
        return 2 if i < self.T - self.k_beta else 3

    def stage_timesteps(self, stage: int) -> list[int]:
        return [t for i, t in enumerate(self.timesteps) if self.stage(i) == stage]

    def forwards_per_branch(self, variant: str) -> dict[str, int]:
        """UNet forward passes per CFG branch, by stage and model (see the cost formula above)."""
        T, ka, kb = self.T, self.k_alpha, self.k_beta
        return {
            "wo_sdi": {"stage3_v": T},
            "bld": {"stage1_v": T - ka, "stage2_v": ka - kb, "stage2_u": ka - kb, "after_tau1_v": kb,
                    "after_tau1_u": kb},
            "bld_rs": {"stage1_v": T - ka, "stage2_v": ka - kb, "stage2_u": ka - kb, "after_tau1_v": kb},
            "bld_rs_rd": {"stage1_v": T - ka, "stage2_v": ka - kb, "stage2_u": ka - kb, "stage3_v": T},
        }[variant]


@dataclass
class Reference:
    """Reference conditions: ``image`` (1, 1, 1024) CLIP embedding, ``latent`` (1, 4, 1, h, w) VAE latent."""

    image: "torch.Tensor"
    latent: "torch.Tensor"


@dataclass
class SDIInputs:
    """One window's conditions at model resolution (H, W pixels; h = H/8, w = W/8 latents), float32.

    coarse (1, 3, F, H, W) in [0, 1]: the *unmasked* coarse render C; mask (1, 1, F, H, W) in {0, 1}: the
    model mask M (1 = regenerate); dwpose (1, 3, F+1, H, W): [P_ref, P_1..F]; ref / ref_nc: I_ref (with
    contours) and I_nc (contour-free); prior (1, 4, F, h, w): E(C) for the noise prior, or None.
    """

    coarse: "torch.Tensor"
    mask: "torch.Tensor"
    dwpose: "torch.Tensor"
    ref: Reference
    ref_nc: Reference
    prior: "torch.Tensor | None" = None

    @property
    def latent_shape(self) -> tuple[int, int, int, int, int]:
        b, _, f, H, W = self.coarse.shape
        return (b, 4, f, H // 8, W // 8)


@dataclass
class SDIResult:
    """z0 (1, 4, F, h, w) final clean latent; C_inpainted (1, 3, F, H, W) in [0, 1] (bld_rs_rd only);
    forwards: UNet calls by stage/model ("stage1_v", ...); tau2 / tau1 timesteps (None for wo_sdi)."""

    z0: "torch.Tensor"
    C_inpainted: "torch.Tensor | None"
    forwards: dict[str, int] = field(default_factory=dict)
    tau2: int | None = None
    tau1: int | None = None


#: on_x0(stage_name, step_index, t, z0_hat) is called with the (blended) clean estimate of every step
X0Callback = Callable[[str, int, int, "torch.Tensor"], None]
#: decode(z (1, 4, F, h, w)) -> (F, H, W, 3) float in [0, 1]
Decoder = Callable[["torch.Tensor"], np.ndarray]


def initial_latent(inp: SDIInputs, cfg: SDIConfig, schedule: DDIMSchedule, generator: "torch.Generator") -> "torch.Tensor":
    """z_T: Gaussian + offset noise (drawn on the CPU from ``generator``), noised prior latent if any."""
    shape = inp.latent_shape
    noise = torch.randn(shape, generator=generator, dtype=torch.float32)
    noise = noise + cfg.offset_noise * torch.randn(shape[:3] + (1, 1), generator=generator, dtype=torch.float32)
    noise = noise.to(inp.coarse.device)
    if inp.prior is None or cfg.noise_prior_t is None:
        return noise
    return schedule.q_sample(inp.prior.float(), cfg.noise_prior_t, noise)


def downsample_mask(mask: "torch.Tensor", size: tuple[int, int]) -> "torch.Tensor":
    """M_down: (1, 1, F, H, W) -> (1, 1, F, h, w) by nearest-neighbour sampling (Eq. 5)."""
    f = mask.shape[2]
    return torch.nn.functional.interpolate(mask.float(), size=(f, *size), mode="nearest")


def blend_x0(x0_v: "torch.Tensor", x0_u: "torch.Tensor", M_down: "torch.Tensor") -> "torch.Tensor":
    """Eq. 5: z0_blend = (1 - M_down) * z0_v + M_down * z0_u."""
    return (1.0 - M_down) * x0_v + M_down * x0_u


class CountingModel:
    """Wraps a denoiser and records every call: ``calls``, ``timesteps`` and whether it was conditional."""

    def __init__(self, model: Denoiser) -> None:
        self.model = model
        self.calls = 0
        self.timesteps: list[int] = []
        self.conditional: list[bool] = []

    def __call__(self, x, t, **conditions):
        self.calls += 1
        self.timesteps.append(int(t.reshape(-1)[0]))
        self.conditional.append(any(v is not None for v in conditions.values()))
        return self.model(x, t, **conditions)


class _Guided:
    """x0 estimates with classifier-free guidance, counting UNet calls per stage tag."""

    def __init__(self, schedule: DDIMSchedule, tally: dict[str, int]) -> None:
        self.schedule = schedule
        self.tally = tally

    def x0(self, model: Denoiser, z, t: int, conditions: dict, scale: float, tag: str):
        tt = torch.full((z.shape[0],), t, dtype=torch.long, device=z.device)
        v = model(z, tt, **conditions).float()
        n = 1
        if scale != 1.0:
            v_u = model(z, tt).float()  # unconditional: every condition None
            v = v_u + scale * (v - v_u)
            n = 2
        self.tally[tag] = self.tally.get(tag, 0) + n
        return self.schedule.x0_from_v(z, v, t)


def _v_conditions(inp: SDIInputs, ref: Reference, coarse: "torch.Tensor") -> dict:
    f = inp.coarse.shape[2]
    return {"image": ref.image, "dwpose": inp.dwpose, "randomref": ref.latent.expand(-1, -1, f, -1, -1),
            "coarse_image": coarse}


def _u_conditions(inp: SDIInputs, ref: Reference) -> dict:
    f = inp.coarse.shape[2]
    return {"image": ref.image, "dwpose": inp.dwpose, "randomref": ref.latent.expand(-1, -1, f, -1, -1)}


def sample_sdi(
    v_theta: Denoiser,
    u_theta: Denoiser | None,
    inp: SDIInputs,
    cfg: SDIConfig,
    generator: "torch.Generator",
    decode: Decoder | None = None,
    on_x0: X0Callback | None = None,
    timings=None,
) -> SDIResult:
    """Sample one window with the configured variant (Algorithm 1 for ``bld_rs_rd``).

    ``decode`` is needed for ``bld_rs_rd`` (the estimate at tau_1); ``u_theta`` for every variant but
    ``wo_sdi``. ``timings``: a :class:`rig2wave.runtime.Timings` receiving seconds per stage. ``cfg`` is
    validated here too (the same ConfigError as the CLI, e.g. for alpha <= beta), so a direct call cannot
    run an incoherent schedule.
    """
    validate(cfg, "sdi")
    sched = DDIMSchedule(cfg.steps)
    plan = StagePlan.of(cfg)
    variant = cfg.resolved_variant
    tally: dict[str, int] = {}
    g = _Guided(sched, tally)
    timed = timings if timings is not None else (lambda name: contextlib.nullcontext())
    notify = on_x0 or (lambda *a: None)

    z_T = initial_latent(inp, cfg, sched, generator)
    M = inp.mask.float()
    masked = torch.cat([inp.coarse * (1.0 - M), M], dim=1)  # [C (1 - M), M]

    def redenoise(coarse: "torch.Tensor", name: str) -> "torch.Tensor":
        """v_theta alone on I_ref and ``coarse`` for all T steps from z_T (stage 3 / plain sampling)."""
        z = z_T
        for i, t in enumerate(sched.timesteps):
            with timed(name):
                x0 = g.x0(v_theta, z, t, _v_conditions(inp, inp.ref, coarse), cfg.guide_scale, f"{name}_v")
                z_prev = sched.ddim_step(z, x0, t)
            notify(name, i, t, x0)
            z = z_prev
        return z

    if variant == "wo_sdi":
        return SDIResult(redenoise(masked, "stage3"), None, tally)

    if u_theta is None:
        raise ConfigError(f"sdi.variant {variant!r} needs the pre-trained model u_theta; none was given")
    M_down = downsample_mask(M, z_T.shape[-2:])
    switch = variant in ("bld_rs", "bld_rs_rd")  # reference switching: I_nc before tau_1
    z = z_T
    x0_tau1 = None
    for i, t in enumerate(sched.timesteps):
        stage = plan.stage(i)
        if stage == 3 and variant == "bld_rs_rd":
            break
        name = "after_tau1" if stage == 3 else f"stage{stage}"
        ref = inp.ref_nc if (switch and stage < 3) else inp.ref
        scale = cfg.guide_scale if stage == 3 else cfg.guide_scale_sdi
        blend = stage == 2 or (stage == 3 and variant == "bld")
        with timed(name):
            x0 = g.x0(v_theta, z, t, _v_conditions(inp, ref, masked), scale, f"{name}_v")
            if blend:
                x0_u = g.x0(u_theta, z, t, _u_conditions(inp, ref), scale, f"{name}_u")
                x0 = blend_x0(x0, x0_u, M_down)
        notify(name, i, t, x0)
        if variant == "bld_rs_rd" and i == plan.T - plan.k_beta - 1:  # t == tau_1: keep the estimate
            x0_tau1 = x0
            break
        z = sched.ddim_step(z, x0, t)

    if variant != "bld_rs_rd":
        return SDIResult(z, None, tally, plan.tau2, plan.tau1)

    if decode is None:
        raise ConfigError("sdi.variant 'bld_rs_rd' needs a VAE decoder for the estimate at tau_1")
    with timed("tau1_decode_poisson"):
        D = decode(x0_tau1)  # (F, H, W, 3) in [0, 1]
        C = inp.coarse[0].permute(1, 2, 3, 0).detach().cpu().double().numpy()  # (F, H, W, 3)
        regen = inp.mask[0, 0].detach().cpu().numpy() > 0.5  # (F, H, W)
        if cfg.poisson == "seamless-clone":  # released: C cloned into D over the keep region
            C_inp = seamless_clone_frames(C, np.asarray(D, dtype=np.float64), regen)
        else:  # ours: keep region exactly C, D's gradients on the regenerate region
            f = poisson_blend_frames(C, np.asarray(D, dtype=np.float64), regen)
            C_inp = np.where(regen[..., None], np.clip(f, 0.0, 1.0), C)
        C_inpainted = torch.from_numpy(C_inp).permute(3, 0, 1, 2)[None].to(inp.coarse.dtype).to(inp.coarse.device)
    coarse_inp = torch.cat([C_inpainted, torch.zeros_like(M)], dim=1)  # [C_inpainted, M_black = 0]
    z0 = redenoise(coarse_inp, "stage3")
    return SDIResult(z0, C_inpainted, tally, plan.tau2, plan.tau1)


__all__ = [
    "VARIANTS", "SDIConfig", "StagePlan", "Reference", "SDIInputs", "SDIResult", "CountingModel",
    "sample_sdi", "blend_x0", "downsample_mask", "initial_latent",
]
