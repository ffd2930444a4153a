"""Memory estimate from the model definitions (meta device) and the offload pool's placement."""

from __future__ import annotations

import pytest

torch = pytest.importorskip("torch")

from rig2wave.diffusion.memory import estimate_refine_peak, parameter_bytes, peak_activation_bytes  # noqa: E402
from rig2wave.diffusion.models import UNetConfig  # noqa: E402
from rig2wave.diffusion.models.clip import CLIPConfig  # noqa: E402
from rig2wave.diffusion.models.vae import VAEConfig  # noqa: E402


def test_peak_activation_bytes_exact_on_a_small_net():
    with torch.device("meta"):
        net = torch.nn.Sequential(torch.nn.Linear(4, 8), torch.nn.ReLU(), torch.nn.Linear(8, 2))
        x = torch.empty(3, 4)
    # linear1 out (3x8) and relu out (3x8) alive together: 2 * 96 bytes; then relu out + linear2 out (3x2)
    assert peak_activation_bytes(net, x) == 2 * 3 * 8 * 4
    assert parameter_bytes(net) == (4 * 8 + 8 + 8 * 2 + 2) * 4
    assert parameter_bytes(net, torch.float16) == (4 * 8 + 8 + 8 * 2 + 2) * 2


def test_refine_estimate_scales_with_frames_precision_and_offload():
    args = (UNetConfig.tiny(), VAEConfig.tiny(), CLIPConfig.tiny(embed_dim=32, text_width=32))
    a = estimate_refine_peak(*args, frames=4, size=(64, 64), precision=torch.float32)
    b = estimate_refine_peak(*args, frames=8, size=(64, 64), precision=torch.float32)
    c = estimate_refine_peak(*args, frames=4, size=(64, 64), precision=torch.bfloat16)
    assert b.unet_activations > 1.7 * a.unet_activations  # ~linear in frames
    assert c.unet_params * 2 == a.unet_params and c.unet_activations < 0.6 * a.unet_activations
    off = estimate_refine_peak(*args, frames=4, size=(64, 64), precision=torch.float32, offload=True)
    assert off.peak < a.peak and "offload" in off.summary()


class _Placed:
    def __init__(self, log, name):
        self.log, self.name, self.device = log, name, "cpu"

    def to(self, device):
        self.device = str(device)
        self.log.append((self.name, self.device))
        return self

    def __call__(self, x, t, **cond):
        return x


def test_offload_pool_keeps_only_the_called_unet_on_the_device():
    from rig2wave.diffusion.pipeline import _Autocast, _Runner, _UNetPool

    log = []
    v, u = _Placed(log, "v"), _Placed(log, "u")
    pool = _UNetPool({"v": v, "u": u}, torch.device("cuda"), offload=True)
    assert (v.device, u.device) == ("cpu", "cpu")  # nothing on the device before a call
    run_v, run_u = (_Runner(pool, n, _Autocast(torch.device("cpu"), "fp32")) for n in "vu")
    x = torch.zeros(1)
    for call, active in ((run_v, "v"), (run_v, "v"), (run_u, "u"), (run_v, "v")):
        call(x, x)
        assert {"v": v.device, "u": u.device}[active] == "cuda"
        assert {"v": v.device, "u": u.device}["u" if active == "v" else "v"] == "cpu"
    log.clear()
    pool2 = _UNetPool({"v": v, "u": u}, torch.device("cuda"), offload=False)
    _Runner(pool2, "u", _Autocast(torch.device("cpu"), "fp32"))(x, x)
    assert (v.device, u.device) == ("cuda", "cuda") and len(log) == 2  # both placed once, never moved
