"""Command-line tests for `longdancediff` (the console entry point and `longdancediff.cli.main`)."""
import importlib.util, json, os, pickle, shutil, subprocess, sys
from pathlib import Path

import numpy as np
import pytest

from longdancediff import cli
from longdancediff.cli import main, COMMANDS

EXE = shutil.which("longdancediff")


def run(*argv, capsys=None):
    "main() in this process: (exit code, stdout, stderr)."
    try: code = main(list(argv))
    except SystemExit as e: code = e.code
    out, err = capsys.readouterr()
    return code, out, err


def have(mod):
    try: return importlib.util.find_spec(f"longdancediff.{mod}") is not None
    except ImportError: return False


# ---------------------------------------------------------------- help and startup

def test_console_script_help():
    assert EXE, "the longdancediff console script is not installed (pip install -e .)"
    res = subprocess.run([EXE, "--help"], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0
    for name in COMMANDS: assert name in res.stdout


@pytest.mark.parametrize("command", list(COMMANDS))
def test_each_subcommand_has_complete_help(command, capsys):
    code, out, err = run(command, "--help", capsys=capsys)
    assert code == 0 and out.startswith(f"usage: longdancediff {command}")
    parser = cli.build_parser([command, "--help"])
    sub = next(a for a in parser._actions if a.dest == "command").choices[command]
    for action in sub._actions:
        if action.help == "==SUPPRESS==": continue
        assert action.help, f"{command}: option {action.option_strings or action.dest} has no help text"
        for opt in action.option_strings: assert opt in out


def test_help_imports_nothing_heavy():
    "`--help` of the command and of every subcommand but `evaluate` (whose options the metrics module defines) is instant."
    code = ("import sys, longdancediff.cli as c\n"
            "for cmd in [[], *[[k] for k in c.COMMANDS if k not in c._HEAVY]]:\n"
            "    try: c.main(cmd + ['--help'])\n"
            "    except SystemExit: pass\n"
            "print(sorted(m for m in ('torch', 'librosa', 'numpy', 'matplotlib') if m in sys.modules))")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip().splitlines()[-1] == "[]"


def test_version(capsys):
    from longdancediff import __version__
    code, out, err = run("--version", capsys=capsys)
    assert code == 0 and __version__ in out + err


def test_no_command_prints_help_and_fails(capsys):
    code, out, err = run(capsys=capsys)
    assert code == 2 and "usage: longdancediff" in err


# ---------------------------------------------------------------- errors are one line

@pytest.mark.parametrize("argv, code, text", [
    (["frobnicate"], 2, "invalid choice: 'frobnicate'"),
    (["dance", "--steps", "0"], 2, "argument --steps: '0' must be > 0"),
    (["dance", "--seconds", "abc"], 2, "argument --seconds: 'abc' is not a number"),
    (["dance", "--sampler", "euler"], 2, "argument --sampler: invalid choice"),
    (["dance", "--out", "x.wav"], 2, "unknown output format wav"),
    (["train"], 2, "the following arguments are required: --data, --out"),
    (["train", "--data", "/no/such/dir", "--out", "x"], 1, "/no/such/dir: no such dataset directory"),
    (["train", "--data", ".", "--out", "x", "--set", "lr"], 2, "--set 'lr': expected KEY=VALUE"),
    (["train", "--data", ".", "--out", "x", "--set", "lrr=1"], 2, "--set: unknown Config field(s) lrr"),
    (["train", "--data", ".", "--out", "x", "--set", "lr=-1"], 1, "lr must be > 0"),
    (["evaluate", "--pred", "/no/pred", "--gt", "/no/gt"], 1, "/no/pred: no such directory (--pred)"),
    (["evaluate", "/no/pred"], 2, "the following arguments are required: --pred, --gt"),
    (["render", "/no/such.npz"], 1, "/no/such.npz: no such dance file"),
    (["dance", "--checkpoint", "/no/such.pt"], 1, "/no/such.pt: no such checkpoint"),
])
def test_errors_are_one_line(argv, code, text, capsys):
    got, out, err = run(*argv, capsys=capsys)
    assert got == code, err
    assert len(err.strip().splitlines()) == 1, err
    assert text in err and "Traceback" not in err


def test_errors_name_the_subcommand(capsys):
    _, _, err = run("dance", "--steps", "x", capsys=capsys)
    assert err.startswith("longdancediff dance: error:")


def test_debug_shows_the_traceback(capsys):
    code, out, err = run("render", "/no/such.npz", "--debug", capsys=capsys)
    assert code == 1 and "Traceback" in err and "/no/such.npz: no such dance file" in err


def test_console_script_error_exit_codes():
    res = subprocess.run([EXE, "dance", "--steps", "-3"], capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1
    res = subprocess.run([EXE, "render", "/no/such.npz"], capture_output=True, text=True, timeout=60)
    assert res.returncode == 1 and res.stderr.strip() == "longdancediff render: error: /no/such.npz: no such dance file"


def test_internal_error_is_one_line_with_hint(monkeypatch, capsys):
    def boom(args): raise KeyError("oops")
    monkeypatch.setitem(COMMANDS, "skeleton", (COMMANDS["skeleton"][0], COMMANDS["skeleton"][1], boom))
    code, out, err = run("skeleton", capsys=capsys)
    assert code == 1 and len(err.strip().splitlines()) == 1
    assert "internal error: KeyError" in err and "--debug" in err


def test_missing_module_is_a_clear_message():
    with pytest.raises(cli.CLIError, match=r"'render' needs the module longdancediff\.nonexistent"):
        cli.need("nonexistent", "'render'")


def test_missing_bundled_checkpoint_says_how_to_train(monkeypatch, capsys):
    monkeypatch.setattr(cli, "DEMO_CHECKPOINT", "assets/no-such-demo.pt")
    code, out, err = run("dance", capsys=capsys)
    assert code == 1 and len(err.strip().splitlines()) == 1
    assert "bundled checkpoint" in err and "is missing" in err and "longdancediff train" in err


# ---------------------------------------------------------------- skeleton (the smoke command)

def test_skeleton_writes_an_image(tmp_path):
    out = tmp_path / "sub" / "skeleton.png"
    res = subprocess.run([EXE, "skeleton", "--out", str(out)], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 10_000
    assert sorted(p.name for p in out.parent.iterdir()) == ["skeleton.png"]


@pytest.mark.parametrize("view", ["front", "side"])
def test_skeleton_views(view, tmp_path, capsys):
    code, out, err = run("skeleton", "--out", str(tmp_path / "s.svg"), "--view", view, "--no-labels", capsys=capsys)
    assert code == 0 and (tmp_path / "s.svg").read_text().lstrip().startswith("<?xml")


def test_skeleton_bad_format(tmp_path, capsys):
    code, out, err = run("skeleton", "--out", str(tmp_path / "s.xyz"), capsys=capsys)
    assert code == 2 and "cannot write this image format" in err
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------- helpers

def test_dance_output_names():
    assert cli._dance_outputs("d", "npz, PKL", 1) == [{"npz": Path("d.npz"), "pkl": Path("d.pkl")}]
    assert [p["pkl"].name for p in cli._dance_outputs("a/d", "pkl", 2)] == ["d_0.pkl", "d_1.pkl"]


def test_parse_set():
    assert cli._parse_set(["a=1", "b=true", "c=x=y", "d=[1, 2]"]) == {"a": 1, "b": True, "c": "x=y", "d": [1, 2]}


# ---------------------------------------------------------------- end to end, with a tiny checkpoint

@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    "An untrained toy-preset checkpoint and a 3 s synthesized song (the mechanics, not the quality, are under test)."
    import torch
    from longdancediff.model import Config, Denoiser
    from longdancediff.data import Normalizer
    from longdancediff.train import save_checkpoint, RunNormalizer
    from longdancediff.music import synth_music, write_wav
    d = tmp_path_factory.mktemp("tiny")
    torch.manual_seed(0)
    c = Config.preset("toy", sample_steps=2)
    norm = RunNormalizer(Normalizer(np.zeros(c.motion_dim), np.ones(c.motion_dim)), Normalizer(np.zeros(c.music_dim), np.ones(c.music_dim)))
    ck = save_checkpoint(d / "tiny.pt", {"config": c.to_dict(), "step": 0, "model": Denoiser(c).state_dict(), "ema": None,
                                          "mi": None, "optimizer": None, "normalizer": norm.state_dict()})
    audio, sr, _ = synth_music(120, 3.0, seed=0)
    return ck, write_wav(d / "song.wav", audio, sr)


def test_dance_writes_npz_and_aist_pickle(tiny, tmp_path):
    ck, song = tiny
    res = subprocess.run([EXE, "dance", "--checkpoint", str(ck), "--music", str(song), "--seconds", "2",
                          "--out", str(tmp_path / "d"), "--quiet"], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.npz", "d.pkl"]
    from longdancediff.sampling import Dance
    from longdancediff.data import load_aist_motion
    d = Dance.load(tmp_path / "d.npz")
    assert len(d) == 120 and d.music == str(song) and np.isfinite(d.joints).all()
    m = load_aist_motion(tmp_path / "d.pkl")                      # other tools' reader of the AIST++ format
    np.testing.assert_allclose(m.poses, d.poses, atol=1e-6); np.testing.assert_allclose(m.trans, d.trans, atol=1e-6)
    assert "wrote" in res.stdout and "2.0 s" in res.stdout


def test_dance_batch_and_whole_music(tiny, tmp_path, capsys):
    ck, song = tiny
    code, out, err = run("dance", "--checkpoint", str(ck), "--music", str(song), "--n", "2", "--seed", "4",
                         "--out", str(tmp_path / "b"), "--format", "npz", "--quiet", "--threads", "1", capsys=capsys)
    assert code == 0, err
    from longdancediff.sampling import Dance
    a, b = Dance.load(tmp_path / "b_0.npz"), Dance.load(tmp_path / "b_1.npz")
    assert len(a) == len(b) == 180                                 # the whole 3 s song
    assert (a.meta["seed"], b.meta["seed"]) == (4, 5) and np.abs(a.poses - b.poses).max() > 1e-3


def test_dance_refuses_a_dance_longer_than_the_music(tiny, tmp_path, capsys):
    ck, song = tiny
    code, out, err = run("dance", "--checkpoint", str(ck), "--music", str(song), "--seconds", "10",
                         "--out", str(tmp_path / "d"), "--quiet", capsys=capsys)
    assert code == 1 and "cannot make a 10.00 s dance" in err and len(err.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


def test_dance_bad_checkpoint_is_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.pt"; bad.write_bytes(b"not a checkpoint")
    code, out, err = run("dance", "--checkpoint", str(bad), "--music", str(bad), capsys=capsys)
    assert code == 1 and len(err.strip().splitlines()) == 1 and "bad.pt" in err and "Traceback" not in err


def test_dance_then_render_and_bvh(tiny, tmp_path, capsys):
    ck, song = tiny
    assert run("dance", "--checkpoint", str(ck), "--music", str(song), "--seconds", "1", "--out", str(tmp_path / "d.pkl"),
               "--quiet", capsys=capsys)[0] == 0
    code, out, err = run("render", str(tmp_path / "d.pkl"), "--out", str(tmp_path / "strip.png"), capsys=capsys)
    assert code == 0, err
    assert (tmp_path / "strip.png").read_bytes()[:4] == b"\x89PNG"
    code, out, err = run("render", str(tmp_path / "d.pkl"), "--out", str(tmp_path / "d.bvh"), capsys=capsys)
    assert code == 0, err
    assert (tmp_path / "d.bvh").read_text().startswith("HIERARCHY")
    code, out, err = run("render", str(tmp_path / "d.pkl"), "--out", str(tmp_path / "d.txt"), capsys=capsys)
    assert code == 2 and "cannot render to .txt" in err


def test_make_toy_data_and_train_and_evaluate(tmp_path, capsys):
    "The data -> train -> dance -> evaluate path on the command line, at the smallest sizes."
    data = tmp_path / "toy"
    code, out, err = run("make-toy-data", str(data), "--n", "3", "--seconds", "3", "--quiet", capsys=capsys)
    assert code == 0, err
    assert (data / "motions").is_dir() and len(list((data / "motions").glob("*.pkl"))) >= 3
    code, out, err = run("make-toy-data", str(data), "--n", "3", "--seconds", "3", "--quiet", capsys=capsys)
    assert code == 1 and "--overwrite" in err
    code, out, err = run("make-toy-data", str(tmp_path / "steady"), "--n", "2", "--seconds", "3", "--tempo-spread", "0",
                         "--tempo-jump", "0", "--quiet", capsys=capsys)
    assert code == 0, err
    info = json.loads((tmp_path / "steady" / "toy_info.json").read_text())
    assert info["tempo_spread"] == info["tempo_jump"] == 0
    saved = json.loads((data / "toy_info.json").read_text())
    assert (saved["tempo_spread"], saved["tempo_jump"]) == (0.15, 0.5)
    code, out, err = run("make-toy-data", str(tmp_path / "bad"), "--n", "2", "--tempo-spread", "0.9", "--quiet", capsys=capsys)
    assert code == 1 and "tempo_spread" in err and "Traceback" not in err and not (tmp_path / "bad").exists()
    code, out, err = run("train", "--data", str(data), "--out", str(tmp_path / "run"), "--preset", "toy", "--steps", "2",
                         "--set", "val_every=1000", "--set", "sample_steps=2", "--quiet", "--threads", "1", capsys=capsys)
    assert code == 0, err
    ck = tmp_path / "run" / "checkpoint.pt"
    assert ck.is_file() and "step 2" in out
    pred = tmp_path / "pred"; pred.mkdir()
    wav = sorted((data / "all_musics").glob("*.wav"))[0]
    code, out, err = run("dance", "--checkpoint", str(ck), "--music", str(wav), "--out", str(pred / wav.stem), "--format", "pkl",
                         "--n", "2", "--quiet", capsys=capsys)
    assert code == 0, err
    code, out, err = run("evaluate", "--pred", str(pred), "--gt", str(data / "motions"), "--seconds", "2", "--allow-short",
                         "--quiet", "--out", str(tmp_path / "metrics.json"), capsys=capsys)
    assert code == 0, err
    res = json.loads((tmp_path / "metrics.json").read_text())
    assert "generated" in res and "ground_truth" in res


def test_dance_with_no_arguments_uses_the_bundled_demo(tiny, tmp_path, monkeypatch, capsys):
    "With the demo checkpoint and track in the package, `longdancediff dance` alone writes dance.npz and dance.pkl."
    ck, song = tiny
    assets = {cli.DEMO_CHECKPOINT: ck, cli.DEMO_MUSIC + ".wav": song}
    monkeypatch.setattr(cli, "_asset", lambda rel: Path(assets.get(rel, tmp_path / "absent" / rel)))
    monkeypatch.chdir(tmp_path)
    code, out, err = run("dance", "--quiet", capsys=capsys)
    assert code == 0, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dance.npz", "dance.pkl"]
    from longdancediff.sampling import Dance
    assert len(Dance.load(tmp_path / "dance.npz")) == 180                  # the whole 3 s demo track


def test_missing_demo_track_asks_for_music(tiny, monkeypatch, tmp_path, capsys):
    ck, _ = tiny
    monkeypatch.setattr(cli, "_asset", lambda rel: Path(ck) if rel == cli.DEMO_CHECKPOINT else tmp_path / "absent" / rel)
    code, out, err = run("dance", capsys=capsys)
    assert code == 1 and "demo track" in err and "--music" in err
