"""The streamed dynamics (frame chunks, no (F, V, 3) arrays) reproduce simulate_detailed for any chunking."""

from __future__ import annotations

import numpy as np
import pytest

import synth
from rig2wave.domain import skinning_transforms
from rig2wave.dynamics import DynamicsConfig, simulate_detailed
from rig2wave.dynamics.simulate import Offsets, simulate_streamed
from rig2wave.render.skinning import lbs


@pytest.mark.parametrize("chunk", [1, 5, 64])
def test_streamed_displacements_match_the_whole_clip(chunk):
    ch = synth.character()
    m = synth.motion(ch.skeleton, "spin", 0.5, 30)
    world, skinned = synth.pose(ch, m)
    cfg = DynamicsConfig(preset="bouncy")  # body collisions on
    whole = simulate_detailed(ch, world, skinned, 30, cfg)

    def skin(idx, w):
        return lbs(ch.mesh.vertices[idx], ch.skin_joints[idx], ch.skin_weights[idx], skinning_transforms(ch.skeleton, w))

    res = simulate_streamed(ch, world, 30, cfg, skin)
    off = Offsets(res, chunk=chunk)
    assert off.shape == (len(world), len(res.vertex), 3) and (np.diff(res.vertex) > 0).all()
    expect = (whole.vertices - skinned)[:, res.vertex]
    assert np.abs(expect).max() > 0.01  # the spin swings hair and skirt
    got = np.stack([off[f] for f in range(len(off))])
    np.testing.assert_allclose(got, expect, atol=1e-6)
    others = np.setdiff1d(np.arange(ch.mesh.num_vertices), res.vertex)
    assert np.array_equal(whole.vertices[:, others], skinned[:, others])  # nothing else moves
    assert np.array_equal(res.joints, whole.joints) and res.report["chains"] == whole.report["chains"]


@pytest.mark.parametrize("hair_model", ["hang", "springs", "strands"])
def test_chain_frames_are_the_whole_clip_loop_for_any_chunk(hair_model):
    """run_chains (one window over the whole clip) = chain_frames in chunks of 1 or 7 frames = the spools."""
    from rig2wave.dynamics.simulate import _chain_drivers, build_rig, chain_frames, run_chains, spool_chains

    ch = synth.character()
    m = synth.motion(ch.skeleton, "violent", 1.0, 30)
    world, _ = synth.pose(ch, m)
    cfg = DynamicsConfig(preset="bouncy", hair_model=hair_model)
    rig = build_rig(ch, cfg)
    S = skinning_transforms(ch.skeleton, world).astype(np.float64)
    jp = world[..., :3, 3].astype(np.float64)
    joints, kin = run_chains(rig, S, jp, 30.0, cfg)
    for chunk in (1, 7):
        parts = list(chain_frames(rig, lambda sl: _chain_drivers(rig, S[sl], jp[sl]), len(S), 30.0, cfg, chunk))
        assert [p[0] for p in parts] == list(range(0, len(S), chunk))
        assert np.array_equal(np.concatenate([p[1] for p in parts]), joints)
        assert np.array_equal(np.concatenate([p[2] for p in parts]), kin)
    sj, sk = spool_chains(ch, rig, world, 30.0, cfg)
    assert np.array_equal(np.asarray(sj), joints) and np.array_equal(sk[3:9], kin[3:9])
