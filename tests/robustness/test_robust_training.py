"""refine / train / dataset under interruption and bad values (issue 9, "What must hold", last item)."""

import json
import shutil

import pytest

from rig2wave.cli import main


def _error(capsys) -> str:
    err = capsys.readouterr().err
    assert err.startswith("rig2wave: error: ") and err.count("\n") == 1 and "Traceback" not in err, err
    return err


def test_interrupted_dataset_build_resumes(tmp_path, monkeypatch, capsys):
    import rig2wave.animate as animate_mod
    from rig2wave.assets import EXAMPLE_DIR
    from rig2wave.training.manifest import read_manifest, verify_record

    shutil.copytree(EXAMPLE_DIR, tmp_path / "drawings" / "girl")
    out = tmp_path / "ds"
    argv = ["dataset", "build", "--drawings", str(tmp_path / "drawings"), "--motions", "wave", "--out", str(out),
            "--size", "32x32", "--max-frames", "2", "--turntable-frames", "2", "--quiet"]
    real, calls = animate_mod.animate, []

    def ctrl_c_on_the_second_clip(*a, **k):
        calls.append(a[3])
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(*a, **k)

    monkeypatch.setattr(animate_mod, "animate", ctrl_c_on_the_second_clip)
    assert main(argv) == 130
    assert "interrupted" in capsys.readouterr().err
    first = calls[0]
    assert (first / "clip.json").is_file() and not (calls[1] / "clip.json").exists()
    stamp = (first / "clip.json").stat().st_mtime_ns
    monkeypatch.setattr(animate_mod, "animate", real)
    assert main(argv) == 0
    recs = read_manifest(out)
    assert sorted(r["clip"] for r in recs) == ["girl__turntable", "girl__wave"]
    for r in recs:
        verify_record(out, r, full=True)
    assert (first / "clip.json").stat().st_mtime_ns == stamp  # the finished clip was skipped, not redone
    assert not [p for p in out.rglob(".*") if ".tmp." in p.name]
    (out / "clips" / "girl__wave" / "clip.json").write_text('{"clip": ')  # a corrupt clip record
    assert main(["dataset", "merge", str(out)]) == 2
    assert "clip.json' is corrupt" in _error(capsys)
    assert len(read_manifest(out)) == 2  # the refused merge rewrote nothing


@pytest.mark.parametrize("argv,match", [
    (["train", "--steps", "0"], "train.steps = 0 is outside"),
    (["train", "--device", "cuda:7x"], "train.device = 'cuda:7x'; use auto, cpu, cuda or cuda:N"),
    (["refine", "ANIM", "--weights", "W", "--steps", "0"], "steps = 0 is outside"),
    (["dataset", "build", "--drawings", "D", "--motions", "wave", "--max-frames", "0"], "max_frames = 0"),
    (["dataset", "build", "--drawings", "D", "--motions", "wave", "--shard", "3/2"], "shard"),
])
def test_bad_training_values_are_one_line(tmp_path, capsys, argv, match):
    argv = [str(tmp_path / a) if a in ("ANIM", "W", "D") else a for a in argv]
    if argv[0] == "train":
        argv += ["--dataset", str(tmp_path / "ds")]
    assert main([*argv, "--out", str(tmp_path / "out")]) == 2
    assert match in _error(capsys)
    assert not (tmp_path / "out").exists()


def test_train_device_cuda_without_cuda(tmp_path, capsys):
    import torch

    if torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    assert main(["train", "--dataset", str(tmp_path), "--out", str(tmp_path / "o"), "--device", "cuda"]) == 2
    assert "torch sees 0 CUDA device(s) (no CUDA); use --device cpu" in _error(capsys)
    assert json.dumps(sorted(p.name for p in tmp_path.iterdir())) == "[]"


@pytest.mark.parametrize("device", ["cuda:x", "mps", "npu", "CUDA", "cuda:300", "", " cuda", "cuda:-1",
                                    "cuda:2147483648", "cpu:0"])
def test_refine_device_values_are_one_line(tmp_path, capsys, device):
    argv = ["refine", str(tmp_path / "anim"), "--weights", str(tmp_path / "w"), "--device", device,
            "--out", str(tmp_path / "out")]
    assert main(argv) == 2
    assert f"refine.device = {device!r}; refine runs on cpu, cuda or cuda:N (N = 0..99, e.g. cuda:0)" in _error(capsys)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("device", ["cuda", "cuda:7"])
def test_refine_device_cuda_without_cuda(tmp_path, capsys, device):
    import torch

    if torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    argv = ["refine", str(tmp_path / "anim"), "--weights", str(tmp_path / "w"), "--device", device,
            "--out", str(tmp_path / "out")]
    assert main(argv) == 2
    err = _error(capsys)
    assert f"refine.device = {device!r}, but torch" in err and "sees no CUDA device; use --device cpu" in err, err
    assert not (tmp_path / "out").exists()


def test_refine_device_index_is_checked_before_torch_parses_it(monkeypatch):
    import torch

    from rig2wave.diffusion.pipeline import check_device
    from rig2wave.errors import ConfigError

    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)  # a machine with 2 GPUs
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 2)
    assert check_device("cuda:1") == torch.device("cuda", 1) and check_device("cuda") == torch.device("cuda", 0)
    with pytest.raises(ConfigError, match=r"'cuda:7', but torch sees 2 CUDA device\(s\) \(cuda:0..cuda:1\)"):
        check_device("cuda:7")
    with pytest.raises(ConfigError, match="refine runs on cpu, cuda or cuda:N"):
        check_device("cuda:300")  # torch.device would read it as cuda:44
