"""`rig2wave train`: bad values are refused before anything runs, and leave no empty --out behind."""

import pytest

pytest.importorskip("torch")

from rig2wave.cli import main  # noqa: E402
from rig2wave.config import check_range  # noqa: E402
from rig2wave.errors import ConfigError  # noqa: E402
from rig2wave.io.files import removed_if_left_empty  # noqa: E402
from rig2wave.training.augment import AugmentConfig  # noqa: E402


def test_check_range_rejects_non_finite():
    for v in (float("nan"), float("inf"), float("-inf")):
        for lo, hi in ((None, None), (0.0, None), (None, 1.0), (0.0, 1.0)):
            with pytest.raises(ConfigError, match="is not a finite number"):
                check_range("x", "v", v, lo, hi)
    check_range("x", "v", 1e300)  # finite and unbounded: fine
    with pytest.raises(ConfigError, match="x.v = 'a' is not a number"):
        check_range("x", "v", "a", 0.0)


def test_size_multiple_of_8():
    AugmentConfig(size=(64, 96)).validate()
    with pytest.raises(ConfigError, match=r"--size\) = 60x60.*multiples of 8.*--size 64x64"):
        AugmentConfig(size=(60, 60)).validate()


@pytest.mark.parametrize("bad, match", [(["--lr", "nan"], "train.lr = nan is not a finite number"),
                                        (["--lr", "inf"], "train.lr = inf"),
                                        (["--size", "60x60"], "multiples of 8")])
def test_train_cli_refuses_bad_values(tmp_path, capsys, bad, match):
    out = tmp_path / "run" / "sub"
    rc = main(["train", "--dataset", str(tmp_path / "nope"), "--out", str(out), "--quiet", *bad])
    assert rc == 2 and match in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_train_failure_leaves_no_empty_out(tmp_path, capsys):
    out = tmp_path / "a" / "run"
    assert main(["train", "--dataset", str(tmp_path / "nope"), "--out", str(out), "--quiet"]) == 2
    assert "nope" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_removed_if_left_empty_keeps_existing_and_non_empty(tmp_path):
    kept = tmp_path / "kept"
    kept.mkdir()
    with pytest.raises(RuntimeError), removed_if_left_empty(kept):
        raise RuntimeError
    assert kept.is_dir()  # it existed before
    new = tmp_path / "new"
    with pytest.raises(RuntimeError), removed_if_left_empty(new):
        new.mkdir()
        (new / "loss.csv").write_text("1")
        raise RuntimeError
    assert (new / "loss.csv").exists()  # something was written: kept


def test_augment_ranges():
    AugmentConfig().validate()
    for kw, match in (({"scale": (0.9, 0.5)}, r"scale\[1\]"), ({"ratio": (float("nan"), 1.0)}, "not a finite"),
                      ({"max_rotation_deg": float("inf")}, "max_rotation_deg")):
        with pytest.raises(ConfigError, match=match):
            AugmentConfig(**kw).validate()


def test_unranged_train_floats_are_finite(tmp_path):
    from rig2wave.config import validate
    from rig2wave.training.data import DataConfig
    from rig2wave.training.train import TrainConfig

    for name in ("grad_clip", "weight_decay", "min_lr_ratio"):
        with pytest.raises(ConfigError, match=f"train.{name} = nan is not a finite number"):
            validate(TrainConfig(dataset="d", out="o", **{name: float("nan")}))
    with pytest.raises(ConfigError, match=r"train.data.augment.scale = \(nan, 1.0\)"):
        validate(TrainConfig(dataset="d", out="o", data=DataConfig(augment=AugmentConfig(scale=(float("nan"), 1.0)))))
