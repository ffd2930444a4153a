"""Write the metric networks' checkpoint manifests (key, shape) from the public architectures, independently
of rig2wave's model classes: torchvision's ``alexnet()`` and ``inception_v3(num_classes=1008,
aux_logits=False)`` constructors as patched by pytorch-fid's ``fid_inception_v3()`` (the patches change
pooling only, no parameters), and lpips' ``NetLinLayer`` heads (``lin{l}.model.1.weight``, 1x1 conv, no bias).

    python tests/evaluation/manifests/make_manifests.py   # rewrites the .tsv files beside this script

Cross-checks (printed): AlexNet 61,100,840 parameters (torchvision's documented count); Inception-v3 with
AuxLogits 27,161,264 (documented) = this manifest's 23,850,960 - 16,392 (fc 1008 vs 1000 classes) + 3,326,696
(AuxLogits).
"""

from __future__ import annotations

import math
from pathlib import Path

HERE = Path(__file__).resolve().parent


def conv(prefix, cin, cout, k, bias=True):
    kh, kw = (k, k) if isinstance(k, int) else k
    rows = [(f"{prefix}.weight", (cout, cin, kh, kw))]
    return rows + ([(f"{prefix}.bias", (cout,))] if bias else [])


def basic(prefix, cin, cout, k):
    """torchvision BasicConv2d: conv (no bias) + BatchNorm2d (weight, bias, running stats, counter)."""
    return conv(f"{prefix}.conv", cin, cout, k, bias=False) + [
        (f"{prefix}.bn.weight", (cout,)), (f"{prefix}.bn.bias", (cout,)), (f"{prefix}.bn.running_mean", (cout,)),
        (f"{prefix}.bn.running_var", (cout,)), (f"{prefix}.bn.num_batches_tracked", ())]


def inception_a(p, cin, pool):
    return (basic(f"{p}.branch1x1", cin, 64, 1) + basic(f"{p}.branch5x5_1", cin, 48, 1)
            + basic(f"{p}.branch5x5_2", 48, 64, 5) + basic(f"{p}.branch3x3dbl_1", cin, 64, 1)
            + basic(f"{p}.branch3x3dbl_2", 64, 96, 3) + basic(f"{p}.branch3x3dbl_3", 96, 96, 3)
            + basic(f"{p}.branch_pool", cin, pool, 1))


def inception_b(p, cin):
    return (basic(f"{p}.branch3x3", cin, 384, 3) + basic(f"{p}.branch3x3dbl_1", cin, 64, 1)
            + basic(f"{p}.branch3x3dbl_2", 64, 96, 3) + basic(f"{p}.branch3x3dbl_3", 96, 96, 3))


def inception_c(p, cin, c7):
    return (basic(f"{p}.branch1x1", cin, 192, 1) + basic(f"{p}.branch7x7_1", cin, c7, 1)
            + basic(f"{p}.branch7x7_2", c7, c7, (1, 7)) + basic(f"{p}.branch7x7_3", c7, 192, (7, 1))
            + basic(f"{p}.branch7x7dbl_1", cin, c7, 1) + basic(f"{p}.branch7x7dbl_2", c7, c7, (7, 1))
            + basic(f"{p}.branch7x7dbl_3", c7, c7, (1, 7)) + basic(f"{p}.branch7x7dbl_4", c7, c7, (7, 1))
            + basic(f"{p}.branch7x7dbl_5", c7, 192, (1, 7)) + basic(f"{p}.branch_pool", cin, 192, 1))


def inception_d(p, cin):
    return (basic(f"{p}.branch3x3_1", cin, 192, 1) + basic(f"{p}.branch3x3_2", 192, 320, 3)
            + basic(f"{p}.branch7x7x3_1", cin, 192, 1) + basic(f"{p}.branch7x7x3_2", 192, 192, (1, 7))
            + basic(f"{p}.branch7x7x3_3", 192, 192, (7, 1)) + basic(f"{p}.branch7x7x3_4", 192, 192, 3))


def inception_e(p, cin):
    return (basic(f"{p}.branch1x1", cin, 320, 1) + basic(f"{p}.branch3x3_1", cin, 384, 1)
            + basic(f"{p}.branch3x3_2a", 384, 384, (1, 3)) + basic(f"{p}.branch3x3_2b", 384, 384, (3, 1))
            + basic(f"{p}.branch3x3dbl_1", cin, 448, 1) + basic(f"{p}.branch3x3dbl_2", 448, 384, 3)
            + basic(f"{p}.branch3x3dbl_3a", 384, 384, (1, 3)) + basic(f"{p}.branch3x3dbl_3b", 384, 384, (3, 1))
            + basic(f"{p}.branch_pool", cin, 192, 1))


def fid_inception():
    rows = (basic("Conv2d_1a_3x3", 3, 32, 3) + basic("Conv2d_2a_3x3", 32, 32, 3) + basic("Conv2d_2b_3x3", 32, 64, 3)
            + basic("Conv2d_3b_1x1", 64, 80, 1) + basic("Conv2d_4a_3x3", 80, 192, 3)
            + inception_a("Mixed_5b", 192, 32) + inception_a("Mixed_5c", 256, 64) + inception_a("Mixed_5d", 288, 64)
            + inception_b("Mixed_6a", 288) + inception_c("Mixed_6b", 768, 128) + inception_c("Mixed_6c", 768, 160)
            + inception_c("Mixed_6d", 768, 160) + inception_c("Mixed_6e", 768, 192) + inception_d("Mixed_7a", 768)
            + inception_e("Mixed_7b", 1280) + inception_e("Mixed_7c", 2048))
    return rows + [("fc.weight", (1008, 2048)), ("fc.bias", (1008,))]


def alexnet():
    feats = [(0, 3, 64, 11), (3, 64, 192, 5), (6, 192, 384, 3), (8, 384, 256, 3), (10, 256, 256, 3)]
    rows = [r for i, a, b, k in feats for r in conv(f"features.{i}", a, b, k)]
    for i, a, b in [(1, 256 * 6 * 6, 4096), (4, 4096, 4096), (6, 4096, 1000)]:
        rows += [(f"classifier.{i}.weight", (b, a)), (f"classifier.{i}.bias", (b,))]
    return rows


def lpips_heads():
    return [(f"lin{i}.model.1.weight", (1, c, 1, 1)) for i, c in enumerate((64, 192, 384, 256, 256))]


def count(rows, params_only=True):
    skip = ("running_mean", "running_var", "num_batches_tracked")
    return sum(math.prod(s) for k, s in rows if not (params_only and k.endswith(skip)))


def write(name, rows, header):
    lines = [f"# {header}", "# key\tshape"] + [f"{k}\t{','.join(map(str, s))}" for k, s in rows]
    (HERE / name).write_text("\n".join(lines) + "\n")
    print(name, len(rows), "entries,", f"{count(rows):,}", "parameters")


if __name__ == "__main__":
    write("alexnet_trunk.tsv", alexnet(), "torchvision alexnet() state_dict = alexnet-owt-7be5be79.pth")
    write("lpips_alex_heads.tsv", lpips_heads(), "lpips v0.1 alex.pth (NetLinLayer heads, use_dropout=True)")
    write("pt_inception.tsv", fid_inception(),
          "pytorch-fid fid_inception_v3() state_dict = pt_inception-2015-12-05-6726825d.pth "
          "(num_batches_tracked rows may be absent from the file)")
