"""DDIM v-prediction schedule against a slow pure-Python float64 reference."""

from __future__ import annotations

import math

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from rig2wave.diffusion.schedule import DDIMSchedule, ddim_timesteps  # noqa: E402
from rig2wave.errors import ConfigError  # noqa: E402


def reference_abar(n=1000, start=0.00085, end=0.012):
    """Scaled-linear betas + zero-terminal-SNR rescale, written as plain loops."""
    betas = []
    for i in range(n):
        s = math.sqrt(start) + (math.sqrt(end) - math.sqrt(start)) * i / (n - 1)
        betas.append(s * s)
    prod, sqrt_abar = 1.0, []
    for b in betas:
        prod *= 1.0 - b
        sqrt_abar.append(math.sqrt(prod))
    first, last = sqrt_abar[0], sqrt_abar[-1]
    sqrt_abar = [(a - last) * first / (first - last) for a in sqrt_abar]
    abar_r = [a * a for a in sqrt_abar]
    alphas = [abar_r[0]] + [abar_r[i] / abar_r[i - 1] for i in range(1, n)]
    prod, out = 1.0, []
    for a in alphas:  # recompute the cumulative product from the rescaled betas, as a sampler would
        prod *= a
        out.append(prod)
    return out


def test_schedule_matches_slow_reference():
    s = DDIMSchedule(20)
    ref = reference_abar()
    assert s.abar.dtype == np.float64
    assert np.allclose(s.abar, ref, rtol=1e-12, atol=1e-15)
    assert s.abar[-1] == 0.0  # zero terminal SNR
    assert abs(s.abar[0] - (1 - 0.00085)) < 1e-12  # first value unchanged by the rescale
    assert np.all(np.diff(s.abar) < 0)


def test_ddim_timesteps_and_prev():
    s = DDIMSchedule(20)
    assert s.timesteps == tuple(range(951, 0, -50))
    assert s.timesteps[0] == 951 and s.timesteps[-1] == 1 and len(s.timesteps) == 20
    assert s.abar_prev(951) == s.abar[901]
    assert s.abar_prev(1) == s.abar[0]  # clamped at 0, as the released code
    assert ddim_timesteps(25) == list(range(961, 0, -40))
    with pytest.raises(ConfigError):
        DDIMSchedule(30)


def test_conversions_round_trip():
    s = DDIMSchedule(20)
    g = torch.Generator().manual_seed(0)
    x0 = torch.randn(2, 4, 3, 5, 5, generator=g, dtype=torch.float64)
    eps = torch.randn(2, 4, 3, 5, 5, generator=g, dtype=torch.float64)
    for t in (1, 451, 949, 951):
        z = s.q_sample(x0, t, eps)
        v = s.v_from_x0_eps(x0, eps, t)
        a, sg = math.sqrt(s.abar[t]), math.sqrt(1 - s.abar[t])
        assert torch.allclose(z, a * x0 + sg * eps)
        assert torch.allclose(v, a * eps - sg * x0)
        assert torch.allclose(s.x0_from_v(z, v, t), x0, atol=1e-12)
        assert torch.allclose(s.eps_from_v(z, v, t), eps, atol=1e-12)
        assert torch.allclose(s.eps_from_x0(z, x0, t), eps, atol=1e-10)


def test_ddim_step_matches_reference_loop():
    """A full 20-step eta=0 DDIM chain with an oracle x0 equals the element-wise float64 reference."""
    s = DDIMSchedule(20)
    ref = reference_abar()
    g = torch.Generator().manual_seed(1)
    z = torch.randn(6, generator=g, dtype=torch.float64)
    target = torch.linspace(-1, 1, 6, dtype=torch.float64)
    zr = [float(v) for v in z]
    for t in s.timesteps:
        z = s.ddim_step(z, target, t)
        ap = ref[max(t - 50, 0)]
        for k in range(6):
            e = (zr[k] - math.sqrt(ref[t]) * float(target[k])) / math.sqrt(1 - ref[t])
            zr[k] = math.sqrt(ap) * float(target[k]) + math.sqrt(1 - ap) * e
    assert np.allclose(z.numpy(), zr, rtol=1e-10, atol=1e-12)
    # lands at abar[0]: the result is target plus a small residual of the initial noise
    assert torch.allclose(z, target, atol=0.1)
    # float32 tensors keep their dtype
    assert s.ddim_step(torch.zeros(3), torch.ones(3), 951).dtype == torch.float32
