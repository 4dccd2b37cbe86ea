"""The toy world: moves, dances, the dataset writer and its overwrite policy.

Failure cases and checks that do not belong in the notebook `02b_toy`."""
import json
import os
import pickle
import re
import subprocess
import sys
import time

import numpy as np
import pytest
import torch

from longdancediff import aist as A, toy as TW
from longdancediff.skeleton import forward_kinematics
from toy_world import digest as _digest, small_toy_set


@pytest.fixture(scope="module")
def toy(tmp_path_factory):
    "A small toy dataset (6 dances of 6 s, 3 music pieces: one each for train, val, test)."
    return small_toy_set(tmp_path_factory)


def test_toy_set_has_the_aist_layout(toy):
    assert sorted(p.name for p in toy.iterdir()) == [TW.TOY_MARKER, "all_musics", "ignore_list.txt", "motions", "splits", "toy_info.json"]
    assert sorted(p.name for p in (toy / "splits").iterdir()) == [f"crossmodal_{s}.txt" for s in ("test", "train", "val")]
    raw = pickle.loads(next((toy / "motions").iterdir()).read_bytes())
    assert set(raw) >= {"smpl_poses", "smpl_trans", "smpl_scaling"}
    assert raw["smpl_poses"].shape[1] == 72 and raw["smpl_scaling"].shape == (1,) and raw["smpl_scaling"][0] > 50

# ---------------------------------------------------------------- the toy generator

def test_make_toy_dataset_is_deterministic_and_seeded(tmp_path):
    a = TW.make_toy_dataset(tmp_path / "a", n=3, seconds=4, seed=11, progress=False)
    b = TW.make_toy_dataset(tmp_path / "b", n=3, seconds=4, seed=11, progress=False)
    c = TW.make_toy_dataset(tmp_path / "c", n=3, seconds=4, seed=12, progress=False)
    assert _digest(a) == _digest(b)
    assert _digest(a) != _digest(c)


def test_make_toy_dataset_is_atomic(tmp_path, monkeypatch):
    out = tmp_path / "toy"
    TW.make_toy_dataset(out, n=2, seconds=3, seed=0, progress=False)
    before = _digest(out)
    with pytest.raises(FileExistsError, match="not empty"):
        TW.make_toy_dataset(out, n=2, seconds=3, seed=1, progress=False)
    def boom(*a, **k): raise RuntimeError("interrupted")
    monkeypatch.setattr(TW, "toy_dance", boom)
    with pytest.raises(RuntimeError, match="interrupted"):
        TW.make_toy_dataset(out, n=2, seconds=3, seed=1, progress=False, overwrite=True)
    assert _digest(out) == before                                  # the old set is untouched
    assert [p.name for p in tmp_path.iterdir()] == ["toy"]         # and no temporary directory is left behind
    with pytest.raises(RuntimeError):
        TW.make_toy_dataset(tmp_path / "fresh", n=2, seconds=3, progress=False)
    assert not (tmp_path / "fresh").exists()


def test_make_toy_dataset_overwrite_replaces(tmp_path):
    out = TW.make_toy_dataset(tmp_path / "toy", n=2, seconds=3, seed=0, progress=False)
    old = _digest(out)
    TW.make_toy_dataset(out, n=2, seconds=3, seed=5, progress=False, overwrite=True)
    assert _digest(out) != old and len(A.AISTPP(out, "all")) == 2


def test_toy_pieces_change_tempo_and_the_dances_follow(tmp_path):
    out = TW.make_toy_dataset(tmp_path / "toy", n=4, seconds=24, seed=2, progress=False, dances_per_music=1)
    info = json.loads((out / "toy_info.json").read_text())
    assert (info["tempo_spread"], info["tempo_jump"], info["version"]) == (0.15, 0.5, TW.TOY_VERSION)
    assert info["section_bars"] == [1, 3]
    moved = jumped = 0
    for mid, m in info["music"].items():
        length = np.diff(m["beats"]) * m["bpm"] / 60                         # in beats at the id's tempo
        assert np.all((length > 0.5 / 1.15 - 1e-4) & (length < 1.5 / 0.85 + 1e-4)), mid
        moved += np.ptp(length[np.abs(np.log(length)) < 0.2]) > 0.05         # tempo changes
        jumped += np.any(np.abs(np.log(length)) > 0.25)                      # held or cut-short beats
    assert moved >= 3 and jumped >= 3
    for seq in A.AISTPP(out, "all"):                                        # and each dance keeps to its beats
        m = seq.load_motion()
        J = forward_kinematics(torch.from_numpy(m.poses.reshape(-1, 24, 3)), torch.from_numpy(m.trans))[0].numpy()
        beats = np.round(np.array(info["music"][seq.music_id]["beats"]) * 60).astype(int)
        assert TW.dance_checks(J, beats)["beat_hits"] >= 0.8, seq.name
    steady = TW.make_toy_dataset(tmp_path / "steady", n=2, seconds=8, seed=2, progress=False, tempo_spread=0, tempo_jump=0)
    for m in json.loads((steady / "toy_info.json").read_text())["music"].values():
        np.testing.assert_allclose(np.diff(m["beats"]), 60 / m["bpm"], atol=2e-6)
    with pytest.raises(ValueError, match="tempo_spread"):
        TW.make_toy_dataset(tmp_path / "bad", n=2, seconds=3, progress=False, tempo_spread=0.5)
    with pytest.raises(ValueError, match="tempo_jump"):
        TW.make_toy_dataset(tmp_path / "bad", n=2, seconds=3, progress=False, tempo_jump=0.6)
    assert not (tmp_path / "bad").exists()


def test_toy_data_dir_is_cached(tmp_path):
    d1 = TW.toy_data_dir(n=2, seconds=3, seed=0, cache_dir=tmp_path)
    stamp = (d1 / "toy_info.json").stat().st_mtime_ns
    d2 = TW.toy_data_dir(n=2, seconds=3, seed=0, cache_dir=tmp_path)
    assert d1 == d2 and (d2 / "toy_info.json").stat().st_mtime_ns == stamp
    assert TW.toy_data_dir(n=2, seconds=3, seed=1, cache_dir=tmp_path) != d1


@pytest.mark.parametrize("bpm", [80, 107, 135])
def test_toy_dances_hit_beats_keep_feet_and_keep_moving(bpm):
    period = 60.0 / bpm
    beats = 0.21 + period * np.arange(int(20 / period))
    for seed in range(3):
        d = TW.toy_dance(beats, 1200, seed=seed, loudness=np.linspace(0.2, 1.0, 1200))
        c = TW.dance_checks(d.joints, d.beat_frames)
        assert c["beat_hits"] >= 0.8, c
        assert c["slide_mm"] < 1.0, c
        assert abs(c["floor"]) < 0.01, c
        assert c["still_frac"] == 0.0, c
        assert c["contact_frac"] > 0.5, c
        J = forward_kinematics(torch.from_numpy(d.poses), torch.from_numpy(d.trans))[0].numpy()
        np.testing.assert_allclose(J, d.joints, atol=1e-4)


def test_every_move_alone_is_beat_aligned_and_does_not_slide():
    beats = 0.1 + 0.5 * np.arange(40)
    for name in TW.MOVES:
        d = TW.toy_dance(beats, 1200, seed=4, moves=[name])
        c = TW.dance_checks(d.joints, d.beat_frames)
        assert c["beat_hits"] >= 0.75 and c["slide_mm"] < 1.0, (name, c)


def test_louder_music_gives_bigger_moves():
    beats = 0.1 + 0.5 * np.arange(40)
    quiet = TW.toy_dance(beats, 1200, seed=7, loudness=np.full(1200, 0.1))
    loud = TW.toy_dance(beats, 1200, seed=7, loudness=np.full(1200, 1.0))
    speed = lambda d: np.linalg.norm(np.diff(d.joints, axis=0), axis=-1).mean()
    assert speed(loud) > 1.5 * speed(quiet)


def test_two_dances_to_the_same_music_differ():
    beats = 0.3 + 0.5 * np.arange(40)
    a, b = TW.toy_dance(beats, 1200, seed=0), TW.toy_dance(beats, 1200, seed=1)
    assert np.abs(a.joints - b.joints).mean() > 0.05
    assert [s[0] for s in a.segments] != [s[0] for s in b.segments]


# ---------------------------------------------------------------- the toy writer never deletes what it did not make
def test_overwrite_refuses_a_users_directory_and_deletes_nothing(tmp_path):
    home = tmp_path / "home"; (home / "docs").mkdir(parents=True)
    (home / "docs" / "thesis.tex").write_text("years of work"); (home / "notes.txt").write_text("mine")
    before = _digest(home)
    with pytest.raises(FileExistsError, match="does not look like a toy dataset made by make_toy_dataset") as e:
        TW.make_toy_dataset(home, n=2, seconds=3, progress=False, overwrite=True)
    assert str(home) in str(e.value)
    assert _digest(home) == before and sorted(p.name for p in tmp_path.iterdir()) == ["home"]


def test_overwrite_refuses_toy_data_with_a_foreign_file(tmp_path):
    out = TW.make_toy_dataset(tmp_path / "toy", n=2, seconds=3, progress=False)
    (out / "motions" / "my_own_capture.bvh").write_text("HIERARCHY")
    before = _digest(out)
    with pytest.raises(FileExistsError, match="motions/my_own_capture.bvh"):
        TW.make_toy_dataset(out, n=2, seconds=3, seed=1, progress=False, overwrite=True)
    assert _digest(out) == before


def test_toy_writer_fills_an_empty_directory_and_refuses_a_file(tmp_path):
    empty = tmp_path / "empty"; empty.mkdir()
    TW.make_toy_dataset(empty, n=2, seconds=3, progress=False)
    assert (empty / TW.TOY_MARKER).is_file() and len(A.AISTPP(empty, "all")) == 2
    mask = os.umask(0); os.umask(mask)
    for d in [empty, empty / "motions", empty / "all_musics"]:
        assert d.stat().st_mode & 0o777 == 0o777 & ~mask, oct(d.stat().st_mode)   # not 0700
    assert (empty / "toy_info.json").stat().st_mode & 0o777 == 0o666 & ~mask
    (tmp_path / "file").write_text("x")
    with pytest.raises(NotADirectoryError, match="file: exists and is not a directory"):
        TW.make_toy_dataset(tmp_path / "file", n=2, seconds=3, progress=False, overwrite=True)
    (tmp_path / "link").symlink_to(empty)
    with pytest.raises(FileExistsError, match="is a symbolic link"):
        TW.make_toy_dataset(tmp_path / "link", n=2, seconds=3, progress=False, overwrite=True)
    assert (empty / TW.TOY_MARKER).is_file()


def test_cli_overwrite_of_a_users_directory_is_refused(tmp_path, capsys):
    from longdancediff.cli import main
    home = tmp_path / "home"; home.mkdir(); (home / "keep.txt").write_text("mine")
    try: code = main(["make-toy-data", str(home), "--n", "2", "--seconds", "3", "--overwrite", "--quiet"])
    except SystemExit as e: code = e.code
    err = capsys.readouterr().err
    assert code == 1, (code, err)
    assert err.startswith("longdancediff make-toy-data: error: ") and "does not look like a toy dataset" in err
    assert "Traceback" not in err
    assert (home / "keep.txt").read_text() == "mine" and sorted(p.name for p in home.iterdir()) == ["keep.txt"]


def test_a_killed_build_leaves_nothing_and_is_cleaned_up(tmp_path):
    out = tmp_path / "toy"
    code = (f"from longdancediff.toy import make_toy_dataset; "
            f"make_toy_dataset({str(out)!r}, n=400, seconds=30, progress=False)")
    proc = subprocess.Popen([sys.executable, "-c", code])
    try:
        deadline = time.time() + 60
        while time.time() < deadline and not list((tmp_path).glob(".ldd-toydata-*/all_musics/*.wav")): time.sleep(0.2)
        assert list(tmp_path.glob(".ldd-toydata-*")), "the build never started"
    finally:
        proc.kill(); proc.wait()
    assert not out.exists()                                              # no half dataset where it was asked for
    (tmp_path / ".ldd-toydata-notapid-000000").mkdir()                   # not ours: kept
    TW.make_toy_dataset(out, n=2, seconds=3, progress=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == [".ldd-toydata-notapid-000000", "toy"]


def test_toy_arguments_are_checked():
    for kw, msg in [(dict(n=0), "n must be an integer in [1, 10000]"), (dict(n=float("nan")), "n must be an integer"),
                    (dict(seconds=float("inf")), "seconds must be a finite number in [2, 600]"),
                    (dict(seed=-1), "seed must be an integer"), (dict(tempo_spread=float("nan")), "tempo_spread must be"),
                    (dict(dances_per_music=0), "dances_per_music must be")]:
        with pytest.raises(ValueError, match=re.escape(msg)):
            TW.make_toy_dataset("/nonexistent/never", **{"progress": False, **kw})


