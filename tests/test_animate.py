import json
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from scipy.spatial.transform import Rotation

sys.path.insert(0, str(Path(__file__).parent / "render"))
from synthetic import boxes_character  # noqa: E402

from rig2wave.animate import AnimateConfig, animate  # noqa: E402
from rig2wave.domain import rest_motion  # noqa: E402
from rig2wave.errors import ConfigError, InputError, Rig2WaveError  # noqa: E402
from rig2wave.render.guidance import SEQUENCES  # noqa: E402


def _motion(c, F=6):
    m = rest_motion(c.skeleton, F, fps=12.0)
    m.rotations[:, 0] = Rotation.from_euler("y", np.linspace(0, np.pi, F)[:, None]).as_matrix()
    m.rotations[:, c.skeleton.index("left_forearm")] = Rotation.from_euler(
        "z", np.linspace(0, 1.2, F)[:, None]).as_matrix()
    m.meta["source"] = "test"
    return m


CFG = dict(size="64x48", glb=False)


def test_animation_folder_layout(tmp_path):
    c = boxes_character()
    out = animate(c, _motion(c), AnimateConfig(**CFG), tmp_path / "anim")
    g = out / "guidance"
    for s in SEQUENCES:
        assert sorted(p.name for p in (g / s).iterdir()) == [f"{i:04d}.png" for i in range(6)]
    for r in ("image.png", "image_nc.png", "pose.png", "mask.png"):
        assert (g / "ref" / r).is_file()
    meta = json.loads((g / "meta.json").read_text())
    assert meta["size"] == [64, 48] and meta["num_frames"] == 6 and meta["fps"] == 12.0
    assert meta["pose_channel_order"] == "unianimate"
    assert np.asarray(Image.open(g / "coarse" / "0000.png")).shape == (48, 64, 3)
    assert np.asarray(Image.open(g / "depth" / "0003.png")).dtype == np.uint16
    m = np.asarray(Image.open(g / "mask" / "0005.png"))
    cm = np.asarray(Image.open(g / "coarse_masked" / "0005.png"))
    assert m.max() == 255 and (cm[m == 255] == 0).all()
    assert len(list((out / "frames").iterdir())) == 6
    assert np.asarray(Image.open(out / "preview.png")).shape == (4 * 48, 6 * 64, 3)
    assert (out / "video.mp4").stat().st_size > 0 and Image.open(out / "video.gif").n_frames == 6
    run = json.loads((out / "run.json").read_text())
    assert run["command"] == "animate" and run["num_frames"] == 6 and run["config"]["size"] == "64x48"
    # the rest frame of the reference equals the rest render in the same framing
    assert np.array_equal(np.asarray(Image.open(g / "ref" / "mask.png")) > 0,
                          np.asarray(Image.open(g / "silhouette" / "0000.png")) > 0)


def test_deterministic_and_dqs(tmp_path):
    c = boxes_character()
    a = animate(c, _motion(c), AnimateConfig(formats=("png",), **CFG), tmp_path / "a")
    b = animate(c, _motion(c), AnimateConfig(formats=("png",), **CFG), tmp_path / "b")
    d = animate(c, _motion(c), AnimateConfig(formats=("png",), skinning="dqs", **CFG), tmp_path / "d")
    for f in ("frames/0004.png", "guidance/pose/0004.png", "guidance/depth/0004.png"):
        assert (a / f).read_bytes() == (b / f).read_bytes()
    # rigid boxes: DQS and LBS agree
    assert np.array_equal(np.asarray(Image.open(a / "frames/0004.png")), np.asarray(Image.open(d / "frames/0004.png")))


def test_transparent_frames(tmp_path):
    c = boxes_character()
    out = animate(c, _motion(c, 2), AnimateConfig(formats=("png", "gif"), transparent=True, **CFG), tmp_path / "t")
    f = np.asarray(Image.open(out / "frames" / "0000.png"))
    assert f.shape == (48, 64, 4) and f[0, 0, 3] == 0 and f[..., 3].max() == 255
    sheet = np.asarray(Image.open(out / "preview.png"))  # its final-frame column is composited on white
    assert (sheet[0, 5 * 64] == 255).all() and (sheet[0, 0] == 255).all()


def test_bad_motion_is_clear_error_and_writes_nothing(tmp_path):
    c = boxes_character()
    zero = rest_motion(c.skeleton, 0)
    with pytest.raises(InputError, match="no frames"):
        animate(c, zero, AnimateConfig(**CFG), tmp_path / "z")
    nan = _motion(c)
    nan.root_positions[2, 1] = np.nan
    with pytest.raises(InputError, match="NaN"):
        animate(c, nan, AnimateConfig(**CFG), tmp_path / "n")
    assert list(tmp_path.iterdir()) == []


ZERO_FRAME_BVH = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Spine
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 10 0
    }
  }
}
MOTION
Frames: 0
Frame Time: 0.0333333
"""


@pytest.mark.parametrize("text", ["HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0\n", ZERO_FRAME_BVH],
                         ids=["truncated", "zero-frames"])
def test_malformed_bvh_surfaces_motion_error(tmp_path, text):
    bvh = tmp_path / "bad.bvh"
    bvh.write_text(text)
    c = boxes_character()
    with pytest.raises(Rig2WaveError, match="bad.bvh"):
        animate(c, bvh, AnimateConfig(**CFG), tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_too_long_motion_is_refused(tmp_path):
    c = boxes_character()
    with pytest.raises(InputError, match="more than 10000"):
        animate(c, rest_motion(c.skeleton, 10_001), AnimateConfig(**CFG), tmp_path / "long")
    with pytest.raises(ConfigError, match="drop gif"):
        animate(c, rest_motion(c.skeleton, 2000), AnimateConfig(size="1024x1024", glb=False), tmp_path / "gif")
    assert list(tmp_path.iterdir()) == []


def test_unwritable_output_and_failure_midway(tmp_path, monkeypatch):
    c = boxes_character()
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(InputError, match="not writable|not a directory"):
        animate(c, _motion(c), AnimateConfig(**CFG), blocker / "anim")
    with pytest.raises(InputError, match="not a directory"):
        animate(c, _motion(c), AnimateConfig(**CFG), blocker)
    # a failure during rendering leaves no partial folder or video, and keeps an earlier output
    good = animate(c, _motion(c), AnimateConfig(**CFG), tmp_path / "anim")
    before = (good / "video.mp4").read_bytes()
    import rig2wave.animate as A

    calls = {"n": 0}
    real = A.draw_openpose

    def flaky(*a, **k):
        calls["n"] += 1
        if calls["n"] > 3:
            raise RuntimeError("boom")
        return real(*a, **k)

    monkeypatch.setattr(A, "draw_openpose", flaky)
    with pytest.raises(RuntimeError):
        animate(c, _motion(c), AnimateConfig(**CFG), tmp_path / "anim")
    assert (good / "video.mp4").read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["anim", "file"]


def test_config_errors():
    with pytest.raises(ConfigError, match="WIDTHxHEIGHT"):
        AnimateConfig(size="big").validate()
    with pytest.raises(ConfigError, match="skinning"):
        AnimateConfig(skinning="cor").validate()
    with pytest.raises(ConfigError, match="formats"):
        AnimateConfig(formats=("avi",)).validate()


# ------------------------------------------------------------------ command line, real characters
def _gif_duration_ms(path):
    """Total play time (Pillow merges identical consecutive frames, adding their durations)."""
    with Image.open(path) as im:
        total = 0
        for i in range(im.n_frames):
            im.seek(i)
            total += im.info["duration"]
    return total


SMALL = ["--size", "64x64", "--end", "4", "--quiet", "--no-glb"]


@pytest.fixture(scope="module")
def example_character_dir(tmp_path_factory):
    from rig2wave.assets import example_paths
    from rig2wave.cli import main

    p = example_paths()
    out = tmp_path_factory.mktemp("ex") / "anim"
    rc = main(["animate", str(p["drawing"]), "--joints", str(p["joints"]), "--hair-front", str(p["hair_front"]),
               "--sdi-front", str(p["sdi_front"]), "--motion", "wave", "--format", "mp4", *SMALL, "--out", str(out)])
    assert rc == 0
    return out


def test_cli_builds_a_drawing_then_animates(example_character_dir):
    out = example_character_dir
    assert (out / "character" / "character.json").is_file() and (out / "video.mp4").is_file()
    assert len(list((out / "guidance" / "pose").iterdir())) == 4
    m = np.asarray(Image.open(out / "guidance" / "mask" / "0002.png"))
    assert m.max() == 255  # the example's SDI regions are masked
    assert not (out / "video.gif").exists()


def test_cli_animates_a_character_folder_with_dqs(example_character_dir, tmp_path):
    from rig2wave.cli import main

    out = tmp_path / "b"
    rc = main(["animate", str(example_character_dir / "character"), "--motion", "jump", "--skinning", "dqs",
               "--format", "gif,png", "--pose-channel-order", "rgb", *SMALL, "--out", str(out)])
    assert rc == 0
    meta = json.loads((out / "guidance" / "meta.json").read_text())
    assert meta["pose_channel_order"] == "rgb" and meta["skinning"] == "dqs" and meta["num_frames"] == 4
    rec = json.loads((out / "run.json").read_text())
    assert rec["seed"] == 0 and rec["inputs"]["motion_arg"] == "jump"
    assert rec["inputs"]["input"] == str(example_character_dir / "character")
    assert _gif_duration_ms(out / "video.gif") == pytest.approx(4 * 1000 / meta["fps"], abs=4 * 10)


def test_demo_runs_end_to_end(tmp_path):
    from rig2wave.cli import main

    out = tmp_path / "demo"
    assert main(["demo", "--out", str(out), "--format", "gif", *SMALL]) == 0
    assert _gif_duration_ms(out / "video.gif") == pytest.approx(4 * 1000 / 30, abs=4 * 10)
    assert (out / "guidance" / "ref" / "pose.png").is_file()


def test_cli_bad_inputs_are_clear_errors(example_character_dir, tmp_path, capsys):
    from rig2wave.cli import main

    char = str(example_character_dir / "character")
    blocker = tmp_path / "f"
    blocker.write_text("x")
    assert main(["animate", char, "--motion", "wave", *SMALL, "--out", str(blocker / "x")]) == 2
    assert "not writable" in capsys.readouterr().err
    bad = tmp_path / "bad.bvh"
    bad.write_text("HIERARCHY\nROOT Hips\n{\n OFFSET 0 0 0\n CHANNELS 3 Xposition\n")
    assert main(["animate", char, "--motion", str(bad), *SMALL, "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "bad.bvh" in err and "Traceback" not in err
    assert main(["animate", char, "--motion", "wave", "--size", "0x5", *SMALL[2:], "--out", str(tmp_path / "o")]) == 2
    assert "size" in capsys.readouterr().err
    assert not (tmp_path / "o").exists() and not any(p.name.startswith(".") for p in tmp_path.iterdir())


@pytest.mark.slow
@pytest.mark.parametrize("name", ["char1", "char2", "char3"])
def test_every_shared_bvh_on_every_shared_character(shared_data, tmp_path, name):
    from shared_paths import SHARED_BVH

    from rig2wave.cli import main

    c = shared_data / "characters" / name
    char_dir = tmp_path / name
    assert main(["build", str(c / "texture.png"), "--mask", str(c / "mask.png"), "--joints",
                 str(c / "char_cfg.yaml"), "--out", str(char_dir), "--quiet"]) == 0
    for bvh in SHARED_BVH:
        out = tmp_path / Path(bvh).stem
        assert main(["animate", str(char_dir), "--motion", str(shared_data / "bvh" / bvh), "--format", "mp4",
                     *SMALL, "--out", str(out)]) == 0
        sil = np.asarray(Image.open(out / "guidance" / "silhouette" / "0003.png"))
        assert sil.max() == 255 and sil[0].max() == 0 and sil[-1].max() == 0  # in frame, not cut off
    # AnimatedDrawings' own motion and retarget configs for the same character
    cfg = shared_data / "config"
    out = tmp_path / "ad_config"
    assert main(["animate", str(char_dir), "--motion", str(cfg / "motion/jumping_jacks.yaml"), "--mapping",
                 str(cfg / "retarget/cmu1_pfp.yaml"), "--format", "mp4", *SMALL, "--out", str(out)]) == 0
    motion = json.loads((out / "run.json").read_text())["motion"]
    assert motion["joint_map"]["left_arm"] == "LeftShoulder" and "cmu1_pfp.yaml" in motion["source_meta"][
        "mapping_profile"]


@pytest.mark.slow
def test_drawing_without_joints_animates(shared_data, tmp_path):
    from rig2wave.cli import main

    c = shared_data / "characters" / "char3"
    out = tmp_path / "auto"
    assert main(["animate", str(c / "texture.png"), "--mask", str(c / "mask.png"), "--motion", "walk",
                 "--format", "gif", *SMALL, "--out", str(out)]) == 0
    pose = np.asarray(Image.open(out / "guidance" / "pose" / "0002.png"))
    assert (pose.reshape(-1, 3).max(1) > 0).mean() > 0.005  # a skeleton was drawn from the automatic joints


def test_cli_motion_source_options_reach_the_motion_config(tmp_path):
    """animate/demo take motions' reading options (--mapping/--up-axis/--unit/--heading) and trimming."""
    import argparse

    from rig2wave.commands import animate as animate_cmd
    from rig2wave.commands import demo as demo_cmd

    for mod, head in ((animate_cmd, ["drawing.png", "--out", "o", "--motion", "x.bvh"]), (demo_cmd, [])):
        p = argparse.ArgumentParser()
        mod.add_arguments(p)
        args = p.parse_args(head + ["--up-axis", "z", "--unit", "0.01", "--heading", "source", "--mapping",
                                    "map.yaml", "--no-foot-cleanup", "--start", "2", "--end", "9", "--fps", "24"])
        m = animate_cmd.config_from_args(args).motion
        assert (m.up_axis, m.unit, m.heading, m.mapping, m.foot_cleanup, m.start, m.end) == \
            ("z", 0.01, "source", "map.yaml", False, 2, 9)
    assert animate_cmd.config_from_args(p.parse_args(["--unit", "cm"])).motion.unit == "cm"


def test_motion_config_reaches_the_bvh_reader(tmp_path, monkeypatch):
    """load_motion passes the motion config (with the output fps) to load_source and retarget."""
    import rig2wave.animate as A

    seen = {}

    def fake_load(name, cfg=None):
        seen["load"] = cfg
        raise InputError("stop here")

    monkeypatch.setattr(A, "load_source", fake_load)
    c = boxes_character()
    cfg = AnimateConfig(fps=24.0, **CFG)
    cfg.motion.up_axis = "z"
    with pytest.raises(InputError, match="stop here"):
        animate(c, "x.bvh", cfg, tmp_path / "o")
    assert seen["load"].up_axis == "z" and seen["load"].fps == 24.0


def test_animated_glb_carries_the_clip(tmp_path):
    """OUT/character.glb is the character animated by the clip (frames, fps, root motion)."""
    from rig2wave.domain import forward_kinematics
    from rig2wave.io.gltf import import_glb

    c = boxes_character()
    m = _motion(c)
    m.root_positions[:, 0] += np.linspace(0, 0.3, m.num_frames)  # walks sideways
    out = animate(c, m, AnimateConfig(size="64x48", formats=("png",), write_guidance=False), tmp_path / "a")
    r = import_glb(out / "character.glb")
    np.testing.assert_allclose(r.times, np.arange(6) / 12.0, atol=1e-6)
    G = forward_kinematics(c.skeleton, m)
    root = r.names.index(c.skeleton.names[0])
    np.testing.assert_allclose(r.anim_translations[:, root], G[:, 0, :3, 3], atol=1e-5)
    assert json.loads((out / "run.json").read_text())["glb"] == "character.glb"


def test_output_fps_resamples_and_trims_after_resampling():
    """--fps resamples the motion (a built-in 30 fps clip to 15 fps: half the frames), --start/--end
    count output frames."""
    import dataclasses

    from rig2wave.animate import load_motion
    from rig2wave.motion import MotionConfig, load_source, retarget

    c = boxes_character()
    # (foot cleanup and the first-frame heading look at the output range itself, so they are off here)
    base = MotionConfig(foot_cleanup=False, heading="source")
    full = load_motion("wave", c, AnimateConfig(motion=base, **CFG))
    cfg = AnimateConfig(fps=15.0, motion=base, **CFG)
    half = load_motion("wave", c, cfg)
    assert full.fps == 30.0 and half.fps == 15.0 and half.num_frames == (full.num_frames + 1) // 2
    np.testing.assert_allclose(half.rotations[3], full.rotations[6], atol=1e-6)  # same instants
    cfg.motion = dataclasses.replace(cfg.motion, start=2, end=6)
    trimmed = load_motion("wave", c, cfg)
    assert trimmed.num_frames == 4
    np.testing.assert_allclose(trimmed.rotations, half.rotations[2:6], atol=1e-6)
    ref = retarget(load_source("wave"), c.skeleton, dataclasses.replace(base, fps=15.0, start=2, end=6))
    np.testing.assert_allclose(trimmed.root_positions, ref.root_positions, atol=1e-7)


def test_quiet_cli_run_prints_nothing_on_stderr(example_character_dir, tmp_path):
    """A real process (ffmpeg is forked): --quiet leaves stderr empty (no warnings from threads/forks)."""
    import subprocess

    out = tmp_path / "q"
    r = subprocess.run([sys.executable, "-m", "rig2wave", "animate", str(example_character_dir / "character"),
                        "--motion", "wave", "--format", "mp4,gif", *SMALL, "--out", str(out)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and r.stderr == "", r.stderr
    assert (out / "video.mp4").stat().st_size > 0


def test_camera_and_rigid_pixels_do_not_depend_on_dynamics(example_character_dir, tmp_path):
    """The camera is fitted on the plain-skinned clip, so a dynamic run frames the character exactly like a
    plain one: pixels outside the SDI regions agree (QA found a 0.5 px shift of the whole character)."""
    from rig2wave.cli import main

    runs = {}
    for mode in ("off", "on"):
        out = tmp_path / mode
        assert main(["animate", str(example_character_dir / "character"), "--motion", "dance", "--dynamics", mode,
                     "--dynamics-preset", "bouncy", "--format", "png", "--size", "96x96", "--end", "12",
                     "--quiet", "--no-glb", "--out", str(out)]) == 0
        runs[mode] = out
    cam = [json.loads((runs[m] / "run.json").read_text())["camera"] for m in ("off", "on")]
    assert cam[0] == cam[1]
    f = "0011.png"
    a, b = (np.asarray(Image.open(runs[m] / "guidance" / "coarse" / f).convert("RGB")) for m in ("off", "on"))
    sdi = np.asarray(Image.open(runs["on"] / "guidance" / "mask" / f)) > 0
    assert (a != b).any()  # the dynamics moved something ...
    sdi_off = np.asarray(Image.open(runs["off"] / "guidance" / "mask" / f)) > 0
    rigid = ~(sdi | sdi_off)
    assert (a[rigid] == b[rigid]).all(axis=-1).mean() > 0.995  # ... but not the framing of the rest


def test_gif_durations_follow_the_frame_rate():
    from rig2wave.io.video import gif_durations

    d = gif_durations(30, 30.0)
    assert all(x % 10 == 0 and x >= 20 for x in d)
    assert sum(d) == 1000 and set(d) == {30, 40}
    assert gif_durations(4, 25.0) == [40, 40, 40, 40]


def test_cli_refuses_build_options_for_a_character_folder_and_unknown_motions_early(example_character_dir,
                                                                                     tmp_path, capsys):
    from rig2wave.cli import main

    char = str(example_character_dir / "character")
    assert main(["animate", char, "--joints", "/nonexistent.yaml", "--motion", "wave", *SMALL,
                 "--out", str(tmp_path / "a")]) == 2
    assert "--joints only apply when building from a drawing" in capsys.readouterr().err
    assert main(["animate", char, "--format", "", "--no-guidance", "--motion", "wave", *SMALL,
                 "--out", str(tmp_path / "b")]) == 2
    assert "--format '' names no output" in capsys.readouterr().err
    from rig2wave.assets import example_paths

    assert main(["animate", str(example_paths()["drawing"]), "--motion", "dancee", *SMALL,
                 "--out", str(tmp_path / "c")]) == 2
    err = capsys.readouterr().err
    assert "unknown motion 'dancee'" in err and "build" not in err
    assert not any((tmp_path / n).exists() for n in "abc")


def test_cli_exports_bvh_and_mixamo_bone_names(tmp_path):
    """animate --export-bvh FILE --bone-names mixamo: the GLB's joints and the BVH carry Mixamo names."""
    from rig2wave.cli import main
    from rig2wave.io.gltf import import_glb
    from rig2wave.motion.bvh import parse_bvh

    c = boxes_character()
    from rig2wave.build import save_character

    save_character(c, tmp_path / "c")
    out, bvh = tmp_path / "a", tmp_path / "m.bvh"
    args = ["animate", str(tmp_path / "c"), "--motion", "wave", "--end", "4", "--size", "64x48", "--format", "png",
            "--no-guidance", "--export-bvh", str(bvh), "--bone-names", "mixamo", "--quiet", "--out", str(out)]
    assert main(args) == 0
    assert import_glb(out / "character.glb").names[0] == "mixamorig:Hips"
    d = parse_bvh(bvh)
    assert d.names[0] == "mixamorig:Hips" and d.num_frames == 4
    assert main([*args[:-1], str(tmp_path / "b")]) == 2  # the BVH exists now: never replaced


def test_every_animate_option_reaches_its_config_field():
    """Each value option and switch of `animate` lands on the AnimateConfig field its table names (a dest or
    field path that does not exist, or a switch that sets the default, fails here)."""
    import argparse

    from rig2wave.commands import animate as animate_cmd
    from rig2wave.commands.animate import OPTION_FIELDS, SWITCH_FIELDS, _set

    p = argparse.ArgumentParser()
    animate_cmd.add_arguments(p)
    dests = {a.dest for a in p._actions}
    assert set(OPTION_FIELDS) <= dests and set(SWITCH_FIELDS) <= dests
    default = AnimateConfig()

    def field(cfg, path):
        for name in path.split("."):
            cfg = getattr(cfg, name)
        return cfg

    for dest, (path, value) in SWITCH_FIELDS.items():
        flag = "--" + dest.replace("_", "-")
        args = p.parse_args(["drawing.png", "--out", "o", "--motion", "x.bvh", flag])
        assert field(default, path) != value
        assert field(animate_cmd.config_from_args(args), path) == value, flag
    args = p.parse_args(["drawing.png", "--out", "o", "--motion", "x.bvh", "--orbit", "90", "--fps", "12", "--dynamics", "off"])
    cfg = animate_cmd.config_from_args(args)
    assert (cfg.camera.orbit_deg, cfg.fps, cfg.dynamics.mode) == (90.0, 12.0, "off")
    for dest, path in OPTION_FIELDS.items():
        field(default, path)  # every path exists
    c = AnimateConfig()
    _set(c, "camera.orbit_deg", 45.0)
    assert c.camera.orbit_deg == 45.0 and default.camera.orbit_deg != 45.0
