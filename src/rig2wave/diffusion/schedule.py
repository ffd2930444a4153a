"""Noise schedule and DDIM (eta = 0) steps of the video model, v-prediction.

Paper, Preliminaries (Eq. 1-4): ``z_t = alpha_t z_0 + sigma_t eps``, ``v_t = alpha_t eps - sigma_t z_0`` and
``z0_hat = alpha_t z_t - sigma_t v`` with ``alpha_t = sqrt(abar_t)``, ``sigma_t = sqrt(1 - abar_t)``.

Constants as in UniAnimate / the released Rigging-to-Waving code:

- 1000 training steps, "scaled linear" betas: ``beta = linspace(sqrt(0.00085), sqrt(0.012), 1000) ** 2``;
- zero-terminal-SNR rescale (Lin et al. 2024): ``sqrt(abar)`` shifted so its last value is 0 and scaled so
  its first value is unchanged (so ``abar[999] == 0``);
- DDIM with ``steps`` steps on the timesteps ``1 + arange(0, 1000, 1000 // steps)`` reversed, i.e.
  951, 901, ..., 1 for 20 steps; the previous cumulative alpha of a step at ``t`` is ``abar[max(t - 50, 0)]``
  (the last step, t = 1, therefore lands on ``abar[0]``, not on 1 — as the released code does).

All coefficients are computed in float64 and applied as Python floats, so a tensor keeps its dtype.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rig2wave.config import check_range
from rig2wave.errors import ConfigError

NUM_TRAIN_TIMESTEPS = 1000
BETA_START = 0.00085
BETA_END = 0.012


def scaled_linear_betas(n: int = NUM_TRAIN_TIMESTEPS, start: float = BETA_START, end: float = BETA_END) -> np.ndarray:
    """(n,) float64 betas, linear in sqrt(beta) ("linear_sd")."""
    return np.linspace(start**0.5, end**0.5, n, dtype=np.float64) ** 2


def rescale_zero_terminal_snr(betas: np.ndarray) -> np.ndarray:
    """(n,) float64 betas whose last cumulative alpha is exactly 0 (terminal SNR = 0)."""
    sqrt_abar = np.sqrt(np.cumprod(1.0 - betas))
    first, last = sqrt_abar[0], sqrt_abar[-1]
    sqrt_abar = (sqrt_abar - last) * first / (first - last)
    abar = sqrt_abar**2
    alphas = np.concatenate([abar[:1], abar[1:] / abar[:-1]])
    return 1.0 - alphas


def ddim_timesteps(steps: int, n_train: int = NUM_TRAIN_TIMESTEPS) -> list[int]:
    """The DDIM timesteps, largest first: ``[951, 901, ..., 1]`` for 20 steps of 1000."""
    stride = n_train // steps
    return [min(int(t), n_train - 1) for t in (1 + np.arange(0, n_train, stride))[::-1]]


@dataclass(frozen=True)
class DDIMSchedule:
    """The v-prediction DDIM sampler's schedule; ``steps`` DDIM steps over 1000 training steps."""

    steps: int = 20
    n_train: int = NUM_TRAIN_TIMESTEPS
    abar: np.ndarray = field(init=False, repr=False, compare=False)  # (n_train,) float64
    timesteps: tuple[int, ...] = field(init=False)

    def __post_init__(self) -> None:
        check_range("schedule", "steps", self.steps, 1, self.n_train)
        if self.n_train % self.steps:
            raise ConfigError(f"schedule.steps = {self.steps} must divide {self.n_train}; use e.g. 10, 20, 25 or 50")
        betas = rescale_zero_terminal_snr(scaled_linear_betas(self.n_train))
        object.__setattr__(self, "abar", np.cumprod(1.0 - betas))
        object.__setattr__(self, "timesteps", tuple(ddim_timesteps(self.steps, self.n_train)))

    @property
    def stride(self) -> int:
        return self.n_train // self.steps

    def alpha_sigma(self, t: int) -> tuple[float, float]:
        """(alpha_t, sigma_t) = (sqrt(abar_t), sqrt(1 - abar_t)) as Python floats."""
        a = float(self.abar[int(t)])
        return a**0.5, (1.0 - a) ** 0.5

    def abar_prev(self, t: int) -> float:
        """Cumulative alpha the DDIM step from ``t`` lands on: ``abar[max(t - stride, 0)]``."""
        return float(self.abar[max(int(t) - self.stride, 0)])

    # --- conversions (Eq. 2 and 4) -------------------------------------------------------------------
    def x0_from_v(self, z_t, v, t: int):
        """z0_hat = alpha_t z_t - sigma_t v (Eq. 4)."""
        a, s = self.alpha_sigma(t)
        return a * z_t - s * v

    def eps_from_v(self, z_t, v, t: int):
        """eps_hat = sigma_t z_t + alpha_t v."""
        a, s = self.alpha_sigma(t)
        return s * z_t + a * v

    def v_from_x0_eps(self, x0, eps, t: int):
        """v = alpha_t eps - sigma_t x0 (Eq. 2), the training target."""
        a, s = self.alpha_sigma(t)
        return a * eps - s * x0

    def eps_from_x0(self, z_t, x0, t: int):
        """eps_hat = (z_t - alpha_t x0) / sigma_t (needs sigma_t > 0, true for every t < 999)."""
        a, s = self.alpha_sigma(t)
        if s == 0.0:
            raise ValueError("eps is undefined at sigma_t = 0")
        return (z_t - a * x0) / s

    def q_sample(self, z0, t: int, noise):
        """z_t = alpha_t z0 + sigma_t noise (Eq. 1)."""
        a, s = self.alpha_sigma(t)
        return a * z0 + s * noise

    def ddim_step(self, z_t, x0, t: int):
        """One DDIM step with eta = 0 from ``z_t`` at ``t`` given the clean estimate ``x0``.

        eps is re-derived from (z_t, x0), so a blended x0 (SDI stage 2) steers the trajectory:
        ``z_prev = sqrt(abar_prev) x0 + sqrt(1 - abar_prev) eps``.
        """
        eps = self.eps_from_x0(z_t, x0, t)
        ap = self.abar_prev(t)
        return ap**0.5 * x0 + (1.0 - ap) ** 0.5 * eps
