"""Dynamics and contours inside animate(): off = plain skinning exactly, auto records its regions
and the secondary-motion figure in run.json."""

import json

import numpy as np

from rig2wave.animate import AnimateConfig, animate, deform
from rig2wave.dynamics import DynamicsConfig
from rig2wave.io.files import read_image
from rig2wave.render.skinning import lbs
from rig2wave.domain import skinning_transforms, forward_kinematics

import synth


def small_cfg(mode):
    return AnimateConfig(size="64x64", formats=("png",), write_guidance=False, glb=False,
                         dynamics=DynamicsConfig(mode=mode))


def test_dynamics_off_is_plain_skinning_exactly():
    ch = synth.character()
    m = synth.motion(ch.skeleton, "sway", 0.5, 30)
    world, verts = deform(ch, m, small_cfg("off"))
    S = skinning_transforms(ch.skeleton, forward_kinematics(ch.skeleton, m))
    assert np.array_equal(verts, lbs(ch.mesh.vertices, ch.skin_joints, ch.skin_weights, S))
    # auto on a character without any region is plain skinning too
    bare = synth.character(hair=False, skirt=False)
    _, v2 = deform(bare, m, small_cfg("auto"))
    S2 = skinning_transforms(bare.skeleton, forward_kinematics(bare.skeleton, m))
    assert np.array_equal(v2, lbs(bare.mesh.vertices, bare.skin_joints, bare.skin_weights, S2))


def test_animate_records_dynamics(tmp_path):
    ch = synth.character()
    m = synth.motion(ch.skeleton, "sway", 0.4, 30)
    out_auto = animate(ch, m, small_cfg("auto"), tmp_path / "auto")
    out_off = animate(ch, m, small_cfg("off"), tmp_path / "off")
    rec = json.loads((out_auto / "run.json").read_text())
    dyn = rec["dynamics"]
    assert dyn["suggested"] is True and {r["name"] for r in dyn["regions"]} == {"hair", "skirt"}
    assert dyn["secondary_motion_px"]["mean_px"] > 0.5
    assert dyn["secondary_motion_m"]["leak_max_m"] == 0.0
    assert rec["config"]["dynamics"]["mode"] == "auto"
    assert json.loads((out_off / "run.json").read_text())["dynamics"]["mode"] == "off"
    a = read_image(out_auto / "frames" / "0010.png")
    b = read_image(out_off / "frames" / "0010.png")
    assert a.shape == b.shape and not np.array_equal(a, b)  # the hair moved


def test_default_is_auto():
    assert AnimateConfig().dynamics.mode == "auto"


def test_contours_only_in_frames_not_in_guidance(tmp_path):
    from rig2wave.style import StyleConfig

    ch = synth.character()
    m = synth.motion(ch.skeleton, "sway", 0.2, 30)
    outs = {}
    for on in (True, False):
        cfg = AnimateConfig(size="64x64", formats=("png",), glb=False, dynamics=DynamicsConfig(mode="off"),
                            style=StyleConfig(enabled=on))
        outs[on] = animate(ch, m, cfg, tmp_path / str(on))
    for seq in ("coarse", "mask", "coarse_masked"):
        assert np.array_equal(read_image(outs[True] / "guidance" / seq / "0003.png"),
                              read_image(outs[False] / "guidance" / seq / "0003.png"))
    styled = read_image(outs[True] / "frames" / "0003.png")
    plain = read_image(outs[False] / "frames" / "0003.png")
    assert not np.array_equal(styled, plain)
    assert np.array_equal(plain[..., :3], read_image(outs[False] / "guidance" / "coarse" / "0003.png")[..., :3])


def test_dynamics_offsets_rebuild_the_simulated_vertices():
    """The GPU path's data (moved vertices and their displacements) + plain skinning = deform's vertices."""
    from rig2wave.animate import dynamics_offsets

    ch = synth.character()
    m = synth.motion(ch.skeleton, "sway", 0.4, 30)
    _, verts = deform(ch, m, small_cfg("auto"))
    world, idx, off = dynamics_offsets(ch, m, small_cfg("auto"))
    S = skinning_transforms(ch.skeleton, world)
    plain = lbs(ch.mesh.vertices, ch.skin_joints, ch.skin_weights, S)
    assert 0 < len(idx) < ch.mesh.num_vertices and off.shape == (len(m.rotations), len(idx), 3)
    plain[:, idx] += off
    np.testing.assert_allclose(plain, verts, atol=1e-6)
    _, idx_off, off_off = dynamics_offsets(ch, m, small_cfg("off"))
    assert len(idx_off) == 0 and off_off.shape[1] == 0


def test_motion_figure_gathered_while_rendering_equals_the_figure_at_once():
    """With keep, the secondary-motion figure comes from the chunks the renderer reads (no second pass over
    the displacements); it equals the figure of one pass over the clip, and deform's on the same vertices."""
    from rig2wave.animate import dynamics_offsets

    ch = synth.character()
    m = synth.motion(ch.skeleton, "sway", 2.5, 30)  # 75 frames: two chunks of 64
    cfg = small_cfg("auto")
    at_once, lazy, kept, calls = {}, {}, {}, []
    dynamics_offsets(ch, m, cfg, at_once)
    _, _, off = dynamics_offsets(ch, m, cfg, lazy, kept)
    assert "secondary_motion_m" not in lazy
    dyn = off.dyn
    real = dyn.displacement
    dyn.displacement = lambda frames: calls.append(frames.start) or real(frames)
    for f in range(len(off)):  # the renderer reads every frame in order: each chunk computed once
        off[f]
    assert kept["motion_figure"].result() == at_once["secondary_motion_m"] and calls == [0, 64]
    fig = at_once["secondary_motion_m"]
    report: dict = {}
    deform(ch, m, cfg, report)
    for k in ("mean_m", "p95_m", "max_m", "leak_max_m"):
        assert abs(fig[k] - report["secondary_motion_m"][k]) < 1e-6, k
    assert fig["mean_m"] > 0.002 and fig["vertices"] == report["secondary_motion_m"]["vertices"]


def test_cpu_fallback_streams_frame_chunks_and_computes_each_displacement_once(tmp_path, monkeypatch):
    """The CPU skinning fallback (skeletons beyond the GPU path's joint limit) reads frame chunks, not an
    (F, V, 3) array, and equals deform's vertices; through animate() each displacement chunk is computed once
    and the secondary-motion figure is the GPU path's."""
    import rig2wave.animate as A
    from rig2wave.dynamics.simulate import StreamedDynamics

    ch = synth.character()
    m = synth.motion(ch.skeleton, "sway", 0.4, 30)
    _, verts = deform(ch, m, small_cfg("auto"))
    world, idx, off = A.dynamics_offsets(ch, m, small_cfg("auto"))
    cpu = A.CpuVertices(ch, skinning_transforms(ch.skeleton, world), "lbs", idx, off, chunk=8)
    for f in range(len(m.rotations)):
        np.testing.assert_allclose(cpu[f], verts[f], atol=1e-6)

    m = synth.motion(ch.skeleton, "sway", 2.2, 30)  # 67 frames: two 64-frame chunks
    calls = []
    real = StreamedDynamics.displacement
    monkeypatch.setattr(StreamedDynamics, "displacement", lambda self, sl: calls.append(sl.start) or real(self, sl))
    figures = {}
    for gpu in (True, False):
        monkeypatch.setattr(A, "gpu_skinning", lambda c, cfg, gpu=gpu: gpu)
        calls.clear()
        cfg = small_cfg("auto")
        cfg.size, cfg.style.enabled = "32x32", False
        out = animate(ch, m, cfg, tmp_path / f"gpu{gpu}")
        assert sorted(calls) == [0, 64], calls  # once per 64-frame chunk
        figures[gpu] = json.loads((out / "run.json").read_text())["dynamics"]["secondary_motion_m"]
    assert figures[True] == figures[False] and figures[True]["mean_m"] > 0
