import numpy as np

from rig2wave.cli import main
from rig2wave.motion import MotionConfig, load_source, reference_skeleton, retarget
from rig2wave.motion.preview import stick_frames, write_previews


def test_stick_frames_show_the_motion():
    sk = reference_skeleton()
    m = retarget(load_source("wave"), sk, MotionConfig(end=60))
    fr = stick_frames(sk, m, size=192)
    assert fr.shape == (60, 192, 384, 3) and fr.dtype == np.uint8
    assert (fr[0] < 128).any()  # something is drawn
    # the raised right arm (blue, image left in the front view) reaches higher at frame 50 than at 0
    blue = (fr[..., 2] > 150) & (fr[..., 0] < 100)
    top = [np.nonzero(blue[f, :, :192].any(axis=1))[0].min() for f in (0, 50)]
    assert top[1] < top[0] - 12


def test_write_previews_and_command(tmp_path, monkeypatch):
    sk = reference_skeleton()
    items = [(n, retarget(load_source(n), sk, MotionConfig(end=4))) for n in ("idle", "jump")]
    paths = write_previews(tmp_path / "p", items, sk, size=64)
    assert sorted(p.name for p in paths) == ["idle.gif", "jump.gif", "motions.png"]
    assert all(p.stat().st_size > 0 for p in paths)
    import rig2wave.motion

    monkeypatch.setattr(rig2wave.motion, "list_motions", lambda: [("bow", "")])  # one clip keeps it quick
    assert main(["motions", "--quiet", "--preview", str(tmp_path / "q")]) == 0
    assert (tmp_path / "q" / "bow.gif").is_file() and (tmp_path / "q" / "motions.png").is_file()
