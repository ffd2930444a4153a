"""animate's per-frame state is computed or spooled per frame chunk: memory flat in clip length (issue 14).

The dynamics path (chains simulated into FrameSpools, displacements read frame by frame, the
secondary-motion figure, the world and skinning transforms of ClipTransforms, the GLB's spring-bone
keyframes) is traced with tracemalloc on a tiny character at two clip lengths: the traced peak may not grow
by more than a few bytes a frame (one (F, C, D+1, 3) float64 array of chain joints is ~2 KB a frame here)."""

from __future__ import annotations

import os
import sys
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent / "dynamics"))
import synth  # noqa: E402

from rig2wave import animate as animate_mod  # noqa: E402
from rig2wave.animate import AnimateConfig, ClipTransforms, dynamics_offsets  # noqa: E402
from rig2wave.domain import forward_kinematics, skinning_transforms  # noqa: E402
from rig2wave.dynamics import DynamicsConfig  # noqa: E402
import rig2wave.dynamics.simulate as simulate_module  # noqa: E402
from rig2wave.dynamics.bake import bake_spring_bones  # noqa: E402
from rig2wave.io.gltf import trs_chunks  # noqa: E402


@pytest.mark.parametrize("chunk", [1, 7, 64])
def test_clip_transforms_equal_the_whole_clip_arrays(chunk):
    ch = synth.character()
    m = synth.motion(ch.skeleton, "violent", 2.0, 30)
    W = forward_kinematics(ch.skeleton, m)
    S = skinning_transforms(ch.skeleton, W)
    w, s = ClipTransforms(ch.skeleton, m, chunk=chunk), ClipTransforms(ch.skeleton, m, skinning=True, chunk=chunk)
    assert w.shape == W.shape and len(s) == len(S)
    assert all(np.array_equal(w[f], W[f]) and np.array_equal(s[f], S[f]) for f in (0, 5, 6, 7, 60, -1))
    for key in (slice(3, 40), slice(50, 99), (9, slice(None), slice(None, 3), 3), (slice(2, 8), 0), (..., 3, 3)):
        assert np.array_equal(w[key], W[key]) and np.array_equal(s[key], S[key])
    assert np.array_equal(np.asarray(w), W)


def _dynamics_path_peak(ch, seconds: float, out: Path, trace: bool = True) -> tuple[int, int]:
    """(frames, traced peak bytes) of animate's dynamics path over a clip of ``seconds`` at 30 fps."""
    m = synth.motion(ch.skeleton, "spin", seconds, 30)
    cfg = AnimateConfig(dynamics=DynamicsConfig(preset="bouncy"))
    if trace:
        tracemalloc.start()
    try:
        base = tracemalloc.get_traced_memory()[0]
        report, keep = {}, {}
        world, moved, offsets = dynamics_offsets(ch, m, cfg, report, keep, spool_dir=out)
        S = ClipTransforms(ch.skeleton, m, skinning=True)
        for f in range(len(world)):  # what the render loop reads, in frame order
            offsets[f], S[f], world[f, :, :3, 3]
        keep["motion_figure"].result()
        res = keep["dynamics"]
        springs = bake_spring_bones(ch, world, res.rig, res.joints, res.kin_joints)
        for _ in trs_chunks(ch.skeleton.parents, world, springs, chunk=32):  # the GLB's keyframes
            pass
        peak = tracemalloc.get_traced_memory()[1] - base
    finally:
        tracemalloc.stop()
    return len(world), peak


def test_dynamics_path_memory_is_flat_in_clip_length(tmp_path, monkeypatch):
    ch = synth.character(skirt=False)
    rig = simulate_module.build_rig(ch, DynamicsConfig(preset="bouncy"))
    C, D1 = rig.chains.rest.shape[:2]
    monkeypatch.setattr(simulate_module, "build_rig", lambda character, cfg: rig)  # built once, untraced
    monkeypatch.setattr(simulate_module, "CHAIN_CHUNK", 32)  # every buffer at full size at both lengths
    monkeypatch.setattr(animate_mod, "MOTION_FIGURE_SAMPLES", 5_000)  # the figure's cap reached at both
    _dynamics_path_peak(ch, 0.5, tmp_path, trace=False)  # imports, caches
    F1, p1 = _dynamics_path_peak(ch, 6.0, tmp_path)  # past the first chunks: every cache full
    F2, p2 = _dynamics_path_peak(ch, 16.0, tmp_path)
    # one frame of one (F, C, D+1, 3) float64 chain array is C (D+1) 24 bytes; the clip before this change
    # held seven such arrays' worth (chain joints, rigid joints, anchors, float64 skinning transforms, ...)
    chain_frame = C * D1 * 3 * 8
    assert (p2 - p1) / (F2 - F1) < 0.5 * chain_frame, (F1, p1, F2, p2, chain_frame)
    assert os.listdir(tmp_path) == []  # the spools' files have no name
