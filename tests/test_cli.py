"""Command-line tests for `longdancediff` (the console entry point and `longdancediff.cli.main`)."""
import importlib.util, json, os, pickle, shutil, subprocess, sys
from pathlib import Path

import numpy as np
import pytest

from longdancediff import cli, commands
from longdancediff.cli import main
from longdancediff.commands import COMMANDS

EXE = shutil.which("longdancediff")


def run(*argv, capsys=None):
    "main() in this process: (exit code, stdout, stderr)."
    try: code = main(list(argv))
    except SystemExit as e: code = e.code
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(autouse=True)
def own_feature_cache(tmp_path_factory, monkeypatch):
    "Every test caches music features in a directory of its own (inherited by the subprocesses), never the user's."
    d = tmp_path_factory.mktemp("feature-cache")
    monkeypatch.setenv("LONGDANCEDIFF_CACHE", str(d))
    return d


@pytest.fixture(autouse=True)
def own_working_dir(tmp_path_factory, monkeypatch):
    """Every test runs in an empty directory of its own, so that the files a user's own `longdancediff dance` left in
    the checkout (`dance.npz`, `dance.mp4`: the README's first command) neither stop a test nor get written over."""
    d = tmp_path_factory.mktemp("cwd")
    monkeypatch.chdir(d)
    return d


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
    code = ("import sys, longdancediff.cli as c, longdancediff.commands as k\n"
            "for cmd in [[], *[[n] for n in k.COMMANDS if n not in k.HEAVY]]:\n"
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
    (["dance", "--steps", "0"], 2, "argument --steps: '0' must be an integer in [1, 10000]"),
    (["dance", "--seconds", "abc"], 2, "argument --seconds: 'abc' is not a number"),
    (["dance", "--sampler", "euler"], 2, "argument --sampler: invalid choice"),
    (["dance", "--out", "x.wav"], 2, "unknown output format wav"),
    (["train"], 2, "the following arguments are required: --data, --out"),
    (["train", "--data", "/no/such/dir", "--out", "x"], 1, "/no/such/dir: no such dataset directory"),
    (["train", "--data", ".", "--out", "x", "--set", "lr"], 2, "--set 'lr': expected KEY=VALUE"),
    (["train", "--data", ".", "--out", "x", "--set", "lrr=1"], 2, "--set: unknown Config field(s) lrr"),
    (["train", "--data", ".", "--out", "x", "--set", "lr=-1"], 2, "--set: lr must be > 0, got -1"),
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
    assert commands._dance_outputs("d", "npz, PKL", 1) == [{"npz": Path("d.npz"), "pkl": Path("d.pkl")}]
    assert [p["pkl"].name for p in commands._dance_outputs("a/d", "pkl", 2)] == ["d_0.pkl", "d_1.pkl"]


def test_parse_set():
    assert commands._parse_set(["a=1", "b=true", "c=x=y", "d=[1, 2]"]) == {"a": 1, "b": True, "c": "x=y", "d": [1, 2]}


# ---------------------------------------------------------------- end to end, with a tiny checkpoint

@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    "An untrained toy-preset checkpoint and a 3 s synthesized song (the mechanics, not the quality, are under test)."
    import torch
    from longdancediff.model import Config, Denoiser
    from longdancediff.data import Normalizer
    from longdancediff.checkpoints import save_checkpoint, RunNormalizer
    from longdancediff.music import write_wav
    from longdancediff.toy_music import synth_music
    d = tmp_path_factory.mktemp("tiny")
    torch.manual_seed(0)
    c = Config.from_preset("toy", sample_steps=2)
    norm = RunNormalizer(Normalizer(np.zeros(c.motion_dim), np.ones(c.motion_dim)), Normalizer(np.zeros(c.music_dim), np.ones(c.music_dim)))
    ck = save_checkpoint(d / "tiny.pt", {"config": c.to_dict(), "step": 0, "model": Denoiser(c).state_dict(), "ema": None,
                                          "mi": None, "optimizer": None, "normalizer": norm.state_dict()})
    audio, sr, _ = synth_music(120, 3.0, seed=0)
    return ck, write_wav(d / "song.wav", audio, sr)


# ---------------------------------------------------------------- every written format read back by every reader of dances
# A BVH keeps its frame time to 8 digits, so its 60 fps comes back as 59.99999 fps, which every frame-rate check must accept.

WRITTEN = ("npz", "pkl", "bvh")

@pytest.fixture(scope="module")
def written(tiny, tmp_path_factory):
    "One 3 s dance in every format the package writes."
    ck, song = tiny
    d = tmp_path_factory.mktemp("written")
    code = main(["dance", "--checkpoint", str(ck), "--music", str(song), "--seconds", "3", "--out", str(d / "src"),
                 "--format", ",".join(WRITTEN), "--quiet", "--threads", "1", "--no-cache"])
    assert code == 0
    return d

@pytest.mark.parametrize("fmt", WRITTEN)
def test_every_dance_option_reads_every_written_format(tiny, written, fmt, tmp_path, capsys):
    ck, song = tiny
    f = str(written / f"src.{fmt}")
    code, _, err = run("dance", "--checkpoint", str(ck), "--music", str(song), "--seconds", "2.5", "--seed-motion", f,
                       "--keyframes", f, "--at", "1,2", "--keep", "upper", "--from", f, "--path", f, "--no-cache",
                       "--out", str(tmp_path / "edited.npz"), "--quiet", "--threads", "1", capsys=capsys)
    assert code == 0, err
    from longdancediff.dance import read_dance
    assert len(read_dance(tmp_path / "edited.npz")) == 150
    for out in ("strip.png", "again.bvh"):
        code, _, err = run("render", f, "--out", str(tmp_path / out), "--quiet", capsys=capsys)
        assert code == 0 and (tmp_path / out).is_file(), err

def test_evaluate_reads_every_written_format(written, tmp_path, capsys):
    (tmp_path / "pred").mkdir()
    for fmt in WRITTEN: shutil.copy(written / f"src.{fmt}", tmp_path / "pred" / f"{fmt}.{fmt}")
    code, _, err = run("evaluate", "--pred", str(tmp_path / "pred"), "--gt", str(tmp_path / "pred"), "--seconds", "3",
                       "--norm-eps", "1e-3", "--quiet", "--out", str(tmp_path / "metrics.json"), capsys=capsys)
    assert code == 0, err

def test_python_m_longdancediff_is_the_command():
    res = subprocess.run([sys.executable, "-m", "longdancediff", "dance", "--seconds", "nan"], capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and res.stderr.startswith("longdancediff dance: error:") and "--seconds" in res.stderr, res.stderr


def test_dance_writes_npz_and_aist_pickle(tiny, tmp_path):
    ck, song = tiny
    res = subprocess.run([EXE, "dance", "--checkpoint", str(ck), "--music", str(song), "--seconds", "2",
                          "--out", str(tmp_path / "d"), "--quiet"], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.npz", "d.pkl"]
    from longdancediff.dance import Dance
    from longdancediff.aist import load_aist_motion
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
    from longdancediff.dance import Dance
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
    before = ck.read_bytes()
    code, out, err = run("train", "--data", str(data), "--out", str(tmp_path / "run"), "--preset", "toy", "--steps", "2",
                         "--quiet", capsys=capsys)                            # an existing run is never restarted over
    assert code == 1 and "--resume" in err and ck.read_bytes() == before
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


def test_train_precision_reaches_the_forward_pass(tmp_path, capsys):
    "`train --precision bf16` trains the same run under bfloat16 autocast: the losses move by its rounding, no more."
    import torch
    from longdancediff.checkpoints import read_log
    data = tmp_path / "toy"
    assert run("make-toy-data", str(data), "--n", "3", "--seconds", "3", "--quiet", capsys=capsys)[0] == 0
    n = torch.get_num_threads()
    losses = {}
    try:
        for prec in ("fp32", "bf16"):
            code, out, err = run("train", "--data", str(data), "--out", str(tmp_path / prec), "--preset", "toy", "--steps", "2",
                                 "--set", "log_every=1", "--set", "val_every=1000", "--precision", prec, "--quiet",
                                 "--threads", "1", capsys=capsys)
            assert code == 0, err
            losses[prec] = np.array([r["loss"] for r in read_log(tmp_path / prec)])
    finally: torch.set_num_threads(n)
    rel = np.abs(losses["bf16"] - losses["fp32"]) / losses["fp32"]
    assert len(rel) == 2 and (rel > 0).all() and (rel < 0.05).all()
    code, out, err = run("train", "--data", str(data), "--out", str(tmp_path / "x"), "--preset", "toy", "--precision", "fp16",
                         capsys=capsys)
    assert code == 2 and "--precision" in err and not (tmp_path / "x").exists()


def test_dance_with_no_arguments_uses_the_bundled_demo(tiny, tmp_path, monkeypatch, capsys):
    "With the demo checkpoint and track in the package, `longdancediff dance` alone writes dance.npz and dance.pkl."
    ck, song = tiny
    assets = {cli.DEMO_CHECKPOINT: ck, cli.DEMO_MUSIC + ".wav": song}
    monkeypatch.setattr(cli, "_asset", lambda rel: Path(assets.get(rel, tmp_path / "absent" / rel)))
    monkeypatch.chdir(tmp_path)
    code, out, err = run("dance", "--quiet", capsys=capsys)
    assert code == 0, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dance.npz", "dance.pkl"]
    from longdancediff.dance import Dance
    assert len(Dance.load(tmp_path / "dance.npz")) == 180                  # the whole 3 s demo track


def test_missing_demo_track_asks_for_music(tiny, monkeypatch, tmp_path, capsys):
    ck, _ = tiny
    monkeypatch.setattr(cli, "_asset", lambda rel: Path(ck) if rel == cli.DEMO_CHECKPOINT else tmp_path / "absent" / rel)
    code, out, err = run("dance", capsys=capsys)
    assert code == 1 and "demo track" in err and "--music" in err


# ---------------------------------------------------------------- hostile input

@pytest.mark.parametrize("argv, option", [
    (["dance", "--guidance", "nan"], "--guidance"), (["dance", "--guidance", "inf"], "--guidance"),
    (["dance", "--eta", "nan"], "--eta"), (["dance", "--eta", "1.5"], "--eta"),
    (["dance", "--seconds", "inf"], "--seconds"), (["dance", "--seconds", "1e999"], "--seconds"),
    (["dance", "--seconds", "-2"], "--seconds"), (["dance", "--steps", "0"], "--steps"),
    (["dance", "--n", "1000000000"], "--n"), (["dance", "--n", "10**9"], "--n"), (["dance", "--seed", "-1"], "--seed"),
    (["dance", "--seam-blend", "-1"], "--seam-blend"), (["dance", "--threads", "0"], "--threads"),
    (["render", "x.npz", "--fps", "nan"], "--fps"), (["render", "x.npz", "--fps", "0"], "--fps"),
    (["make-toy-data", "d", "--tempo-spread", "inf"], "--tempo-spread"), (["make-toy-data", "d", "--seconds", "nan"], "--seconds"),
    (["make-toy-data", "d", "--n", "99999999"], "--n"),
    (["train", "--data", ".", "--out", "r", "--steps", "0"], "--steps"),
    (["train", "--data", ".", "--out", "r", "--set", "lr=nan"], "--set"),
    (["train", "--data", ".", "--out", "r", "--set", "lr=Infinity"], "--set"),
    (["train", "--data", ".", "--out", "r", "--set", "lr=1e999"], "--set"),
    (["evaluate", "--pred", ".", "--gt", ".", "--fps", "nan"], "--fps"),
    (["evaluate", "--pred", ".", "--gt", ".", "--seconds", "inf"], "--seconds"),
    (["evaluate", "--pred", ".", "--gt", ".", "--freeze-pose-mm", "nan"], "--freeze-pose-mm"),
    (["evaluate", "--pred", ".", "--gt", ".", "--n-frames", "0"], "--n-frames"),
])
def test_bad_numbers_exit_2_naming_the_option(argv, option, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    code, out, err = run(*argv, capsys=capsys)
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and option in err and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []


def test_directory_given_as_a_file(tmp_path, capsys):
    code, out, err = run("dance", "--checkpoint", str(tmp_path), capsys=capsys)
    assert code == 1 and "is a directory" in err and "no such" not in err
    code, out, err = run("render", str(tmp_path), capsys=capsys)
    assert code == 1 and f"{tmp_path}: is a directory, not a dance file" in err
    code, out, err = run("train", "--data", str(tmp_path), "--out", str(tmp_path / "r"), "--config", str(tmp_path), capsys=capsys)
    assert code == 1 and "is a directory, not a config file" in err
    f = tmp_path / "file"; f.write_text("x")
    code, out, err = run("train", "--data", str(f), "--out", str(tmp_path / "r"), capsys=capsys)
    assert code == 1 and "is a file, not a directory" in err
    code, out, err = run("skeleton", "--out", str(f / "s.png"), capsys=capsys)
    assert code == 1 and "is a file, not a directory" in err and len(err.strip().splitlines()) == 1


def test_music_directory_is_a_directory(tiny, tmp_path, capsys):
    ck, _ = tiny
    code, out, err = run("dance", "--checkpoint", str(ck), "--music", str(tmp_path), "--out", str(tmp_path / "d"), capsys=capsys)
    assert code == 1 and f"{tmp_path}: is a directory, not a music file" in err


@pytest.mark.parametrize("device, code, text", [
    ("garbage", 2, "--device 'garbage' is not a torch device"), ("tpu", 2, "--device 'tpu' is not a torch device"),
    ("cuda:7", 1, "device 'cuda:7' is not available"), ("mps", 1, "device 'mps' is not available")])
def test_bad_device_is_refused_before_any_work(device, code, text, tiny, tmp_path, capsys):
    import torch
    if device == "cuda:7" and torch.cuda.device_count() > 7: pytest.skip("this machine has 8 GPUs")
    ck, song = tiny
    got, out, err = run("dance", "--checkpoint", str(ck), "--music", str(song), "--device", device, "--out", str(tmp_path / "d"),
                        capsys=capsys)
    assert got == code and text in err and len(err.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


def test_no_cuda_is_named(monkeypatch):
    import torch
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    with pytest.raises(cli.CLIError, match="device 'cuda' is not available: torch sees no CUDA GPU"): cli._device("cuda")
    assert cli._device("auto") == "cpu" and cli._device("cpu") == "cpu"


@pytest.mark.parametrize("where", ["front", "back", "middle"])
def test_debug_works_anywhere(where, capsys):
    argv = {"front": ["--debug", "render", "/no/such.npz"], "back": ["render", "/no/such.npz", "--debug"],
            "middle": ["render", "--debug", "/no/such.npz"]}[where]
    code, out, err = run(*argv, capsys=capsys)
    assert code == 1 and "Traceback" in err and err.strip().endswith("/no/such.npz: no such dance file")


@pytest.mark.parametrize("exc, text", [
    (MemoryError(), "out of memory while running 'skeleton'"),
    (OSError(28, "No space left on device", "/x/out.png"), "/x/out.png: No space left on device"),
    (OSError(30, "Read-only file system", "/ro/out.png"), "/ro/out.png: Read-only file system"),
    (OSError(13, "Permission denied", "/root/out.png"), "/root/out.png: Permission denied"),
    (OSError(36, "File name too long", "/x/" + "y" * 300), "file name too long"),
    (OverflowError("int too large to convert"), "a number is too large"),
    (pickle.UnpicklingError("invalid load key"), "not a readable pickle"),
    (RuntimeError("CUDA error: out of memory"), "the torch device failed"),
])
def test_user_errors_are_not_internal(exc, text, monkeypatch, capsys):
    def boom(args): raise exc
    monkeypatch.setitem(COMMANDS, "skeleton", (COMMANDS["skeleton"][0], COMMANDS["skeleton"][1], boom))
    code, out, err = run("skeleton", capsys=capsys)
    assert code == 1 and len(err.strip().splitlines()) == 1
    assert text in err and "internal error" not in err, err


def test_memory_error_of_dance_says_what_to_shrink(monkeypatch, capsys):
    def boom(args): raise MemoryError()
    monkeypatch.setitem(COMMANDS, "dance", (COMMANDS["dance"][0], COMMANDS["dance"][1], boom))
    code, out, err = run("dance", capsys=capsys)
    assert code == 1 and "out of memory while running 'dance'; try a shorter --seconds or a smaller --n" in err


def test_our_type_errors_are_user_errors_others_are_bugs(monkeypatch, capsys):
    from longdancediff.files import as_float_tensor
    def ours(args): as_float_tensor("text", "poses")
    def theirs(args): return None + 1
    for f, internal in ((ours, False), (theirs, True)):
        monkeypatch.setitem(COMMANDS, "skeleton", (COMMANDS["skeleton"][0], COMMANDS["skeleton"][1], f))
        code, out, err = run("skeleton", capsys=capsys)
        assert code == 1 and ("internal error: TypeError" in err) == internal, err


def test_outputs_are_refused_and_untouched_then_overwritten(tmp_path, capsys):
    out = tmp_path / "s.png"; out.write_bytes(b"keep me")
    code, o, err = run("skeleton", "--out", str(out), capsys=capsys)
    assert code == 1 and f"{out}: already exists; use --overwrite" in err and out.read_bytes() == b"keep me"
    code, o, err = run("skeleton", "--out", str(out), "--overwrite", capsys=capsys)
    assert code == 0 and out.read_bytes()[:4] == b"\x89PNG"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.png"]


def test_dance_refuses_existing_outputs_before_work(tiny, tmp_path, capsys):
    ck, song = tiny
    (tmp_path / "d.pkl").write_bytes(b"old")
    code, out, err = run("dance", "--checkpoint", str(ck), "--music", str(song), "--seconds", "1", "--out", str(tmp_path / "d"),
                         "--quiet", capsys=capsys)
    assert code == 1 and "d.pkl: already exists; use --overwrite" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.pkl"] and (tmp_path / "d.pkl").read_bytes() == b"old"
    code, out, err = run("dance", "--checkpoint", str(ck), "--music", str(song), "--seconds", "1", "--out", str(tmp_path / "d"),
                         "--quiet", "--overwrite", capsys=capsys)
    assert code == 0, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.npz", "d.pkl"] and (tmp_path / "d.pkl").read_bytes() != b"old"


def test_one_failing_format_leaves_no_file(tiny, tmp_path, monkeypatch, capsys):
    ck, song = tiny
    from longdancediff import bvh
    def broken(dance, path, **kw): Path(path).write_text("half"); raise ValueError(f"{path}: the BVH writer broke")
    monkeypatch.setattr(bvh, "write_bvh", broken)
    (tmp_path / "d.npz").write_bytes(b"old")
    code, out, err = run("dance", "--checkpoint", str(ck), "--music", str(song), "--seconds", "1", "--out", str(tmp_path / "d"),
                         "--format", "npz,pkl,bvh", "--n", "2", "--overwrite", "--quiet", capsys=capsys)
    assert code == 1 and "the BVH writer broke" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.npz"] and (tmp_path / "d.npz").read_bytes() == b"old"


def test_long_output_names_work(tiny, tmp_path, capsys):
    ck, song = tiny
    stem = tmp_path / ("x" * 250)
    code, out, err = run("dance", "--checkpoint", str(ck), "--music", str(song), "--seconds", "1", "--out", str(stem),
                         "--format", "npz,pkl", "--quiet", capsys=capsys)
    assert code == 0, err
    assert sorted(len(p.name) for p in tmp_path.iterdir()) == [254, 254]
    code, out, err = run("dance", "--checkpoint", str(ck), "--music", str(song), "--seconds", "1", "--out", str(stem),
                         "--n", "2", "--quiet", capsys=capsys)                 # x..._0.npz would be 256 bytes: refused at once
    assert code == 1 and "bytes long" in err and len(list(tmp_path.iterdir())) == 2
    code, out, err = run("skeleton", "--out", str(tmp_path / ("s" * 251 + ".png")), capsys=capsys)
    assert code == 0, err


def test_dance_checkpoint_may_be_a_run_directory(tiny, tmp_path, capsys):
    ck, song = tiny
    run_dir = tmp_path / "run"; run_dir.mkdir(); shutil.copy(ck, run_dir / "checkpoint.pt")
    code, out, err = run("dance", "--checkpoint", str(run_dir), "--music", str(song), "--seconds", "1",
                         "--out", str(tmp_path / "d.npz"), "--quiet", capsys=capsys)
    assert code == 0, err


def test_dance_reads_only_the_music_it_needs(tiny, tmp_path, monkeypatch, capsys):
    "dance analyses only the dance's length plus one music window of the file."
    ck, song = tiny
    from longdancediff import sampling
    seen = {}
    real = sampling.music_features
    def partial(path, feature_set="paper", cache_dir=None, duration=None, **kw):
        seen["duration"] = duration
        return real(path, feature_set=feature_set, duration=duration)
    monkeypatch.setattr(sampling, "music_features", partial)
    code, out, err = run("dance", "--checkpoint", str(ck), "--music", str(song), "--seconds", "1",
                         "--out", str(tmp_path / "d.npz"), "--quiet", capsys=capsys)
    assert code == 0, err
    from longdancediff.model import Config
    c = Config.from_preset("toy")
    assert seen["duration"] == pytest.approx(1 + c.music_len / c.fps)
    from longdancediff.dance import Dance
    assert Dance.load(tmp_path / "d.npz").music == str(song)


def test_dance_caches_music_features_and_no_cache_turns_it_off(tiny, tmp_path, own_feature_cache, monkeypatch, capsys):
    "The second dance to a song reads its features from the user's cache, with the same dance; --no-cache reads none."
    ck, song = tiny
    from longdancediff import music
    args = ["dance", "--checkpoint", str(ck), "--music", str(song), "--seconds", "1", "--quiet", "--overwrite"]
    assert run(*args, "--out", str(tmp_path / "a.npz"), capsys=capsys)[0] == 0
    assert len(list(own_feature_cache.glob("toy-*.npy"))) == 1
    def boom(*a, **k): raise AssertionError("features recomputed")
    monkeypatch.setattr(music, "_extract", boom)
    code, out, err = run(*args, "--out", str(tmp_path / "b.npz"), capsys=capsys)
    assert code == 0, err
    a, b = np.load(tmp_path / "a.npz"), np.load(tmp_path / "b.npz")
    assert all(np.array_equal(a[k], b[k]) for k in a.files)
    code, out, err = run(*args, "--no-cache", "--out", str(tmp_path / "c.npz"), capsys=capsys)
    assert code == 1 and "features recomputed" in err                     # --no-cache computes them afresh


def test_dance_with_an_unwritable_cache_still_dances(tiny, tmp_path, monkeypatch, capsys):
    "A cache that cannot be written costs a one-line warning, not the dance."
    ck, song = tiny
    (tmp_path / "file").write_text("not a directory")
    monkeypatch.setenv("LONGDANCEDIFF_CACHE", str(tmp_path / "file" / "cache"))
    code, out, err = run("dance", "--checkpoint", str(ck), "--music", str(song), "--seconds", "1", "--quiet",
                         "--out", str(tmp_path / "d.npz"), capsys=capsys)
    assert code == 0, err
    assert (tmp_path / "d.npz").exists() and "could not cache the music features" in err


def test_shipped_demo_features_are_current():
    "The bundled track's features in the package are what the extraction computes now, for both spans `dance` reads."
    from longdancediff import music
    from longdancediff.sampling import load_dance_model
    c = load_dance_model(cli.bundled_checkpoint()).config
    track = cli.bundled_music()
    fresh = music.music_features(track, feature_set=c.feature_set)
    for seconds in (None, 20.0):                         # `dance` and `dance --seconds 20` (the README's commands)
        span = None if seconds is None else music._span(0, seconds + c.music_len / c.fps)
        p = cli._asset(cli.DEMO_FEATURES) / f"{c.feature_set}-{music._key(track, None, c.feature_set, span)}.npy"
        assert p.is_file(), f"{p.name} missing: run python tools/demo_features.py"
        # equal to float32 rounding: the BLAS thread count changes the last bits of the mel and tempogram products
        np.testing.assert_allclose(np.load(p), fresh[:len(np.load(p))], rtol=1e-5, atol=1e-4)


def test_evaluate_refuses_existing_metrics(tmp_path, capsys):
    (tmp_path / "metrics.json").write_text("{}")
    code, out, err = run("evaluate", "--pred", str(tmp_path), "--gt", str(tmp_path), "--out", str(tmp_path), capsys=capsys)
    assert code == 1 and "metrics.json: already exists; use --overwrite" in err
    assert (tmp_path / "metrics.json").read_text() == "{}"


def test_render_refuses_existing_output(tiny, tmp_path, capsys):
    ck, song = tiny
    assert run("dance", "--checkpoint", str(ck), "--music", str(song), "--seconds", "1", "--out", str(tmp_path / "d.npz"),
               "--quiet", capsys=capsys)[0] == 0
    (tmp_path / "d.bvh").write_text("old")
    code, out, err = run("render", str(tmp_path / "d.npz"), "--out", str(tmp_path / "d.bvh"), capsys=capsys)
    assert code == 1 and "already exists; use --overwrite" in err and (tmp_path / "d.bvh").read_text() == "old"
    code, out, err = run("render", str(tmp_path / "d.npz"), "--out", str(tmp_path / "d.bvh"), "--overwrite", capsys=capsys)
    assert code == 0 and (tmp_path / "d.bvh").read_text().startswith("HIERARCHY")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.bvh", "d.npz"]


def test_train_allow_new_data_needs_resume(tmp_path, capsys):
    code, out, err = run("train", "--data", str(tmp_path), "--out", str(tmp_path / "r"), "--allow-new-data", capsys=capsys)
    assert code == 2 and "--allow-new-data only applies with --resume" in err


def test_make_toy_data_help_says_what_overwrite_deletes(capsys):
    code, out, err = run("make-toy-data", "--help", capsys=capsys)
    text = " ".join(out.split())
    assert code == 0 and "delete it with everything in it" in text and "never deleted" in text


def test_unwritable_output_place_is_named(tmp_path, monkeypatch, capsys):
    "Where the output's folder may not be written (checked with os.access, as root always may), the command stops first."
    real = os.access
    monkeypatch.setattr(os, "access", lambda p, mode, **kw: False if Path(p) == tmp_path else real(p, mode, **kw))
    code, out, err = run("skeleton", "--out", str(tmp_path / "new" / "s.png"), capsys=capsys)
    assert code == 1 and f"no permission to write in {tmp_path}" in err and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("argv, code, text", [
    (["dance", "--out", ""], 2, "--out '': expected a file name or a stem"),
    (["dance", "--out", "."], 2, "expected a file name or a stem"),
    (["dance", "--out", "a\x00b"], 1, "cannot contain a NUL byte"),
    (["skeleton", "--out", "a\x00b.png"], 1, "cannot contain a NUL byte"),
    (["render", "a\x00b.npz"], 1, "cannot contain a NUL byte"),
])
def test_odd_paths_are_named(argv, code, text, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    got, out, err = run(*argv, capsys=capsys)
    assert got == code and text in err and len(err.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


def test_a_failed_temporary_file_is_reported_by_its_place(monkeypatch, capsys):
    def boom(args): raise FileNotFoundError(2, "No such file or directory", "/proc/.ldd-1-abc.tmp.png")
    monkeypatch.setitem(COMMANDS, "skeleton", (COMMANDS["skeleton"][0], COMMANDS["skeleton"][1], boom))
    code, out, err = run("skeleton", capsys=capsys)
    assert code == 1 and "/proc: cannot write a file here (No such file or directory)" in err


def test_stale_temporary_files_are_cleaned(tmp_path, capsys):
    "A temporary file left by a killed run (its process is gone) is removed by the next command writing there; others stay."
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True).stdout.strip()
    stale, mine = tmp_path / f".ldd-{dead}-abcdef.tmp.png", tmp_path / "keep.txt"
    stale.write_bytes(b"half"); mine.write_text("mine")
    code, out, err = run("skeleton", "--out", str(tmp_path / "s.png"), capsys=capsys)
    assert code == 0, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.txt", "s.png"]


# ---------------------------------------------------------------- evaluate: splits and the ground-truth protocol

@pytest.fixture(scope="module")
def toy_layout(tmp_path_factory):
    d = tmp_path_factory.mktemp("evalsplits") / "toy"
    assert main(["make-toy-data", str(d), "--n", "8", "--seconds", "3", "--quiet"]) == 0
    return d


@pytest.mark.parametrize("split, n", [("test", 2), ("test,val", 4), ("val,test,val", 4)])
def test_evaluate_split_counts(toy_layout, tmp_path, capsys, split, n):
    out = tmp_path / "m.json"
    code, _, err = run("evaluate", "--pred", str(toy_layout), "--gt", str(toy_layout), "--n-frames", "120", "--split", split,
                       "--norm-eps", "0.01", "--quiet", "--out", str(out), capsys=capsys)
    assert code == 0, err
    res = json.loads(out.read_text())
    assert res["generated"]["n_pred"] == res["generated"]["n_gt"] == n == len(res["gt_files"])


def test_evaluate_default_split_is_the_40_piece_protocol(toy_layout, tmp_path, capsys):
    out = tmp_path / "m.json"
    assert run("evaluate", "--pred", str(toy_layout), "--gt", str(toy_layout), "--n-frames", "120", "--norm-eps", "0.01",
               "--quiet", "--out", str(out), capsys=capsys)[0] == 0
    res = json.loads(out.read_text())
    want = set()
    for s in ("val", "test"): want |= set((toy_layout / "splits" / f"crossmodal_{s}.txt").read_text().split())
    assert {Path(f).stem for f in res["gt_files"]} == want and res["settings"]["split"] == "val,test"


def test_evaluate_unknown_split_is_a_usage_error(toy_layout, tmp_path, capsys):
    code, out, err = run("evaluate", "--pred", str(toy_layout), "--gt", str(toy_layout), "--split", "tset",
                         "--out", str(tmp_path / "m.json"), capsys=capsys)
    assert code == 2 and "choose from train, val, test, all" in err and "tset" in err
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "m.json").exists()


def test_evaluate_bailando_protocol(toy_layout, tmp_path, capsys):
    out = tmp_path / "m.json"
    code, _, err = run("evaluate", "--pred", str(toy_layout), "--gt", str(toy_layout), "--n-frames", "120", "--norm-eps", "0.01",
                       "--gt-protocol", "bailando", "--quiet", "--out", str(out), capsys=capsys)
    assert code == 0, err
    res = json.loads(out.read_text())
    n_all = len(list((toy_layout / "motions").glob("*.pkl"))) - len((toy_layout / "ignore_list.txt").read_text().split())
    assert res["generated"]["n_gt"] == res["settings"]["n_reference"] == n_all and res["generated"]["n_pred"] == 4
    assert res["settings"]["gt_protocol"] == "bailando" and res["ground_truth"]["FID_k"] > 0
    code, _, err = run("evaluate", "--pred", str(toy_layout), "--gt", str(toy_layout), "--gt-protocol", "edge", capsys=capsys)
    assert code == 2 and "--gt-protocol" in err


def test_dance_precision_option(tiny, tmp_path, capsys):
    ck, song = tiny
    code, out, err = run("dance", "--checkpoint", str(ck), "--music", str(song), "--seconds", "1", "--precision", "bf16",
                         "--out", str(tmp_path / "p"), "--format", "npz", "--quiet", "--threads", "1", capsys=capsys)
    assert code == 0, err
    from longdancediff.dance import Dance
    d = Dance.load(tmp_path / "p.npz")
    assert d.meta["precision"] == "bf16" and np.isfinite(d.joints).all() and len(d) == 60
    from longdancediff.model import resolve_precision
    code, out, err = run("dance", "--checkpoint", str(ck), "--music", str(song), "--seconds", "1", "--precision", "auto",
                         "--sampler", "dpm++", "--steps", "2", "--out", str(tmp_path / "a"), "--format", "npz", "--quiet",
                         "--threads", "1", capsys=capsys)
    assert code == 0, err
    d = Dance.load(tmp_path / "a.npz")
    assert (d.meta["precision"], d.meta["sampler"], d.meta["steps"]) == (resolve_precision("auto", "cpu"), "dpm++", 2)
    code, out, err = run("dance", "--checkpoint", str(ck), "--music", str(song), "--precision", "fp16",
                         "--out", str(tmp_path / "q"), "--quiet", capsys=capsys)
    assert code == 2 and "--precision" in err and "invalid choice" in err and not (tmp_path / "q.npz").exists()


def test_dance_refresh_option(tiny, tmp_path, capsys):
    ck, song = tiny
    code, out, err = run("dance", "--checkpoint", str(ck), "--music", str(song), "--seconds", "1", "--refresh", "2",
                         "--steps", "4", "--out", str(tmp_path / "r"), "--format", "npz", "--quiet", "--threads", "1", capsys=capsys)
    assert code == 0, err
    from longdancediff.dance import Dance
    d = Dance.load(tmp_path / "r.npz")
    assert (d.meta["refresh"], d.meta["steps"]) == ([2, 2], 4) and np.isfinite(d.joints).all()
    code, out, err = run("dance", "--checkpoint", str(ck), "--music", str(song), "--seconds", "1", "--refresh", "2,4",
                         "--steps", "4", "--out", str(tmp_path / "s"), "--format", "npz", "--quiet", "--threads", "1", capsys=capsys)
    assert code == 0, err
    assert Dance.load(tmp_path / "s.npz").meta["refresh"] == [2, 4]
    for bad in ("0", "2,0", "1,2,3", "two"):
        code, out, err = run("dance", "--checkpoint", str(ck), "--music", str(song), "--refresh", bad,
                             "--out", str(tmp_path / "q"), "--quiet", capsys=capsys)
        assert code == 2 and "--refresh" in err and not (tmp_path / "q.npz").exists(), bad


def test_option_caps_match_the_package_limits():
    "The parser keeps its own copies of two limits and the samplers (so that --help imports neither numpy nor torch): they must agree."
    from longdancediff import config, files, diffusion
    assert (cli.MAX_FPS, cli.MAX_GUIDANCE, cli.SAMPLERS) == (files.MAX_FPS, config.MAX_GUIDANCE, diffusion.SAMPLERS)
