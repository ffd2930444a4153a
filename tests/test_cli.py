import os
import subprocess
import sys

from rig2wave.cli import COMMANDS, main


def test_env_runs(capsys):
    assert main(["env"]) == 0
    out = capsys.readouterr().out
    assert "rig2wave" in out and "numpy" in out


def test_every_command_module_exists():
    import importlib

    for name, (module, _) in COMMANDS.items():
        mod = importlib.import_module(f"rig2wave.commands.{module}")
        assert callable(mod.add_arguments) and callable(mod.run), name


def test_help_lists_commands():
    out = subprocess.run([sys.executable, "-m", "rig2wave", "--help"], capture_output=True, text=True)
    assert out.returncode == 0
    for name in COMMANDS:
        assert name in out.stdout


def test_geometry_half_imports_without_torch():
    code = (
        "import sys; sys.modules['torch'] = None\n"
        "import rig2wave.domain, rig2wave.io.files, rig2wave.cli\n"
        "from rig2wave.cli import main; assert main(['env']) == 0\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr


def test_no_command_is_a_usage_error():
    out = subprocess.run([sys.executable, "-m", "rig2wave"], capture_output=True, text=True)
    assert out.returncode == 2 and out.stdout == ""
    assert "COMMAND" in out.stderr and "build" in out.stderr
    assert main([]) == 2


def test_evaluate_out_errors(tmp_path, capsys):
    import numpy as np

    from rig2wave.io.files import write_image

    vid = tmp_path / "vid"
    for i in range(2):
        write_image(vid / f"{i:04d}.png", np.full((32, 32, 3), 40 * i, np.uint8))
    args = ["evaluate", str(vid), "--reference", str(vid), "--no-secondary-motion", "--quiet"]
    for out in (tmp_path, "/proc/x.json"):
        assert main(args + ["--out", str(out)]) == 2
        assert f"'{out}" in capsys.readouterr().err
    assert main(args + ["--out", str(tmp_path / "r" / "report.json")]) == 0
    assert (tmp_path / "r" / "report.json").is_file()


def test_non_finite_options_are_config_errors(tmp_path, capsys):
    """Every float field of every config is checked by config.validate, with or without a range check."""
    for argv, named in ((["animate", "nope.png", "--motion", "wave", "--orbit", "inf"], "animate.camera.orbit_deg = inf"),
                        (["animate", "nope.png", "--motion", "wave", "--fps", "nan"], "animate.fps = nan")):
        assert main([*argv, "--out", str(tmp_path / "o"), "--quiet"]) == 2
        assert f"{named} is not a finite number" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_usage_errors_name_the_subcommand_once(capsys):
    """One 'rig2wave:' prefix; an unknown option names the subcommand it was given to and its help."""
    assert main(["build", "d.png", "--out", "X", "--no-such-option"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == ("rig2wave: error: build: unrecognized arguments: --no-such-option; "
                   "see 'rig2wave build --help'")
    assert main(["animate", "x", "--fps", "abc"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("rig2wave:") == 1 and err.startswith("rig2wave: error: animate: argument --fps")
    assert main(["--no-such-option"]) == 2
    assert capsys.readouterr().err.strip() == ("rig2wave: error: unrecognized arguments: --no-such-option; "
                                               "see 'rig2wave --help'")


def test_thread_defaults_fill_only_unset_variables_of_render_commands():
    from rig2wave.cli import THREAD_DEFAULTS, thread_defaults

    assert thread_defaults("animate", {}) == THREAD_DEFAULTS
    got = thread_defaults("build", {"LP_NUM_THREADS": "2"})  # an exported value wins
    assert "LP_NUM_THREADS" not in got and got["OPENBLAS_NUM_THREADS"] == "1"
    assert thread_defaults("train", {}) == {} and thread_defaults(None, {}) == {}


def test_cli_sets_thread_defaults_before_numpy_loads_and_restores_them():
    code = ("import os, sys\nimport rig2wave.cli as c\nassert 'numpy' not in sys.modules\nseen = {}\n"
            "c._run = lambda argv, chosen: seen.update(os.environ) or 0\nc.main(['animate'])\n"
            "print('ENV', seen.get('LP_NUM_THREADS'), seen.get('OPENBLAS_NUM_THREADS'), os.environ.get('LP_NUM_THREADS'))")
    env = {k: v for k, v in os.environ.items() if k not in ("LP_NUM_THREADS", "OPENBLAS_NUM_THREADS")}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert out.returncode == 0, out.stderr
    assert "ENV 0 1 None" in out.stdout  # set for the command (and its child processes), gone after it
