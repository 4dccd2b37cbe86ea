"""Data module: representation, safe loading, the AIST++ index, the toy dataset and the training windows.

Failure cases and integration checks that do not belong in the notebook `02_data`."""
import hashlib
import json
import os
import pickle
import re
import shutil
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np
from probes import probe
import pytest
import torch

from longdancediff import data as D
from longdancediff.skeleton import axis_angle_to_matrix, forward_kinematics

TOY = dict(music_len=60, past_len=30, future_len=10, stride=10, feature_set="toy")


@pytest.fixture(scope="module")
def toy(tmp_path_factory):
    "A small toy dataset (6 dances of 6 s, 3 music pieces: one each for train, val, test)."
    return D.make_toy_dataset(tmp_path_factory.mktemp("toy") / "aist_plusplus_final", n=6, seconds=6, seed=3,
                              progress=False)


@pytest.fixture(scope="module")
def feature_cache(tmp_path_factory):
    return tmp_path_factory.mktemp("features")


def _copy(toy, tmp_path) -> Path:
    dst = tmp_path / "copy"
    shutil.copytree(toy, dst)
    return dst


def _digest(root: Path) -> dict:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(root.rglob("*")) if p.is_file()}


# ---------------------------------------------------------------- representation

def test_round_trip_recovers_rotations_translation_and_joints():
    rng = np.random.default_rng(0)
    poses = rng.normal(scale=1.5, size=(3, 40, 24, 3)).astype(np.float32)
    trans = rng.normal(size=(3, 40, 3)).astype(np.float32)
    x = D.encode_motion(poses, trans)
    assert x.shape == (3, 40, 295) and x.dtype == np.float32
    p2, t2, j2 = D.decode_motion(x, return_joints=True)
    np.testing.assert_allclose(axis_angle_to_matrix(torch.from_numpy(p2)).numpy(),
                               axis_angle_to_matrix(torch.from_numpy(poses)).numpy(), atol=1e-4)
    np.testing.assert_allclose(t2, trans, atol=1e-6)
    ref = forward_kinematics(torch.from_numpy(poses), torch.from_numpy(trans))[0].numpy()
    np.testing.assert_allclose(j2, ref, atol=1e-4)
    rep = D.MotionRep()
    np.testing.assert_allclose(rep.part(x, "positions"), ref, atol=1e-5)


def test_velocities_are_backward_differences_with_frame0_copied():
    rng = np.random.default_rng(1)
    poses, trans = rng.normal(size=(10, 72)).astype(np.float32), rng.normal(size=(10, 3)).astype(np.float32)
    x = D.encode_motion(poses, trans, fps=30.0)
    rep = D.MotionRep()
    pos, vel = rep.part(x, "positions"), rep.part(x, "velocities")
    np.testing.assert_allclose(vel[1:], (pos[1:] - pos[:-1]) * 30.0, atol=1e-4)
    np.testing.assert_array_equal(vel[0], vel[1])


def test_encode_is_differentiable_through_rotations():
    poses = torch.randn(5, 24, 3, requires_grad=True)
    x = D.encode_motion(poses, torch.zeros(5, 3))
    x[..., D.MotionRep().slices["positions"]].square().sum().backward()
    assert torch.isfinite(poses.grad).all() and poses.grad.abs().sum() > 0


def test_encode_rejects_bad_shapes():
    with pytest.raises(ValueError, match="at least 2 frames"):
        D.encode_motion(np.zeros((1, 24, 3)), np.zeros((1, 3)))
    with pytest.raises(ValueError, match="expected 295"):
        D.decode_motion(torch.zeros(2, 3, 290))


# ---------------------------------------------------------------- normalizer

def test_normalizer_constant_dims_and_checkpoint_round_trip(tmp_path):
    rng = np.random.default_rng(2)
    X = rng.normal(5.0, 3.0, size=(400, 6)); X[:, 4] = -2.5
    n = D.Normalizer.fit(X)
    assert n.constant.tolist() == [False] * 4 + [True, False]
    Z = n.normalize(X)
    assert np.abs(Z[:, 4]).max() == 0.0
    np.testing.assert_allclose(n.denormalize(Z), X, atol=1e-9)
    torch.save({"norm": n.state_dict()}, tmp_path / "ckpt.pt")
    sd = torch.load(tmp_path / "ckpt.pt", weights_only=True)["norm"]
    n2 = D.Normalizer.from_state_dict(sd)
    np.testing.assert_array_equal(n2.normalize(X), Z)
    n3 = D.Normalizer.load(n.save(tmp_path / "stats.npz"))
    np.testing.assert_array_equal(n3.constant, n.constant)
    Zt = n.normalize(torch.from_numpy(X).float())
    assert Zt.dtype == torch.float32
    np.testing.assert_allclose(Zt.numpy(), Z, atol=1e-5)


def test_normalizer_rejects_bad_statistics():
    with pytest.raises(ValueError, match="finite"):
        D.Normalizer([0.0, np.nan], [1.0, 1.0])
    with pytest.raises(ValueError, match="differ in size"):
        D.Normalizer([0.0], [1.0, 1.0])


# ---------------------------------------------------------------- safe unpickling

class _Reduce:
    def __init__(self, fn, args): self.fn, self.args = fn, args
    def __reduce__(self): return (self.fn, self.args)


@pytest.mark.parametrize("attack", ["os.system", "eval", "exec", "subprocess.call"])
def test_crafted_pickles_are_refused_and_never_run(tmp_path, attack):
    marker = tmp_path / "ran"
    payload = {"os.system": (os.system, (f"touch {marker}",)),
               "eval": (eval, (f"open({str(marker)!r}, 'w').close()",)),
               "exec": (exec, (f"open({str(marker)!r}, 'w').close()",)),
               "subprocess.call": (subprocess.call, (["touch", str(marker)],))}[attack]
    f = tmp_path / "evil.pkl"
    f.write_bytes(pickle.dumps({"smpl_poses": _Reduce(*payload), "smpl_trans": np.zeros((2, 3))}))
    with pytest.raises(D.UnsafePickleError, match="refused: not a pickle of numpy arrays \\(it asks for '") as e:
        D.safe_pickle_load(f)
    assert isinstance(e.value, ValueError)
    assert str(f) in str(e.value)
    with pytest.raises(D.UnsafePickleError):
        D.load_aist_motion(f)
    assert not marker.exists()
    with open(f, "rb") as fh: pickle.load(fh)                       # the same file really is an attack
    assert marker.exists()


@pytest.mark.parametrize("protocol", range(0, pickle.HIGHEST_PROTOCOL + 1))
def test_plain_motion_pickles_load_with_every_protocol(tmp_path, protocol):
    obj = {"smpl_poses": np.arange(144, dtype=np.float64).reshape(2, 72), "smpl_trans": np.ones((2, 3), np.float32),
           "smpl_scaling": np.array([2.0]), "smpl_loss": np.float64(0.25), "extra": [1, 2.5, ("a", None, True)],
           "objects": np.array([1.0, "x"], dtype=object)}
    f = tmp_path / "ok.pkl"
    f.write_bytes(pickle.dumps(obj, protocol=protocol))
    back = D.safe_pickle_load(f)
    np.testing.assert_array_equal(back["smpl_poses"], obj["smpl_poses"])
    assert back["extra"] == obj["extra"] and back["smpl_loss"] == 0.25
    m = D.load_aist_motion(f)
    np.testing.assert_allclose(m.trans, 0.5)


def test_corrupt_pickle_is_a_clear_error(tmp_path):
    f = tmp_path / "cut.pkl"
    f.write_bytes(pickle.dumps({"smpl_poses": np.zeros((3, 72))})[:40])
    with pytest.raises(ValueError, match="not a readable pickle"):
        D.safe_pickle_load(f)


@pytest.mark.parametrize("obj,msg", [
    ({"smpl_poses": np.zeros((4, 72)), "smpl_trans": np.zeros((4, 3)), "smpl_scaling": np.array([0.0])}, "expected a positive"),
    ({"smpl_poses": np.zeros((4, 72)), "smpl_trans": np.zeros((3, 3)), "smpl_scaling": np.array([1.0])}, "to match smpl_poses"),
    ({"smpl_poses": np.zeros((4, 72)), "smpl_trans": np.full((4, 3), np.inf), "smpl_scaling": np.array([1.0])}, "smpl_trans has NaN or inf in 4"),
    ({"smpl_poses": np.zeros((4, 72)), "smpl_trans": np.zeros((4, 3)), "smpl_scaling": np.array([1.0, 2.0])}, "expected 1"),
    ({"poses": np.zeros((4, 72))}, "unknown motion layout: missing"),
    ({"smpl_poses": "abc", "smpl_trans": np.zeros((4, 3)), "smpl_scaling": np.array([1.0])}, "not a numeric array"),
    ({"smpl_poses": np.full((4, 72), np.nan), "smpl_trans": np.zeros((4, 3)), "smpl_scaling": np.array([1.0])}, "smpl_poses has NaN or inf in 4 frame"),
    ({"smpl_poses": np.zeros((4, 72)), "smpl_trans": np.zeros((4, 3)), "smpl_scaling": np.array([-2.0])}, "expected a positive"),
    ({"smpl_poses": np.zeros((4, 72)), "smpl_trans": np.zeros((4, 3)), "smpl_scaling": np.array([np.inf])}, "smpl_scaling has NaN or inf"),
    ({"smpl_poses": np.zeros((4, 72)), "smpl_trans": np.ones((4, 3)), "smpl_scaling": np.array([1e-320])}, "translation in metres overflows"),
    ({"smpl_poses": np.zeros((0, 72)), "smpl_trans": np.zeros((0, 3)), "smpl_scaling": np.array([1.0])}, "only 0 frame"),
    ({"smpl_poses": np.zeros((4, 70)), "smpl_trans": np.zeros((4, 3)), "smpl_scaling": np.array([1.0])}, "expected \\(N, 72\\)"),
    ({"smpl_poses": np.zeros((4, 72), complex), "smpl_trans": np.zeros((4, 3)), "smpl_scaling": np.array([1.0])}, "not a numeric array"),
    ([np.zeros((4, 72))], "expected a dict"),
])
def test_bad_motion_files_name_the_file(tmp_path, obj, msg):
    f = tmp_path / "gBR_sBM_cAll_d04_mBR0_ch02.pkl"
    f.write_bytes(pickle.dumps(obj))
    with pytest.raises(ValueError, match=msg) as e:
        D.load_aist_motion(f)
    assert str(f) in str(e.value)


# ---------------------------------------------------------------- the AIST++ index on the toy set

def test_toy_set_has_the_aist_layout(toy):
    assert sorted(p.name for p in toy.iterdir()) == [D.TOY_MARKER, "all_musics", "ignore_list.txt", "motions", "splits", "toy_info.json"]
    assert sorted(p.name for p in (toy / "splits").iterdir()) == [f"crossmodal_{s}.txt" for s in ("test", "train", "val")]
    raw = pickle.loads(next((toy / "motions").iterdir()).read_bytes())
    assert set(raw) >= {"smpl_poses", "smpl_trans", "smpl_scaling"}
    assert raw["smpl_poses"].shape[1] == 72 and raw["smpl_scaling"].shape == (1,) and raw["smpl_scaling"][0] > 50


def test_loader_reads_the_toy_set(toy):
    every = D.AISTPP(toy, "all")
    assert len(every) == 6 and len(every.ignored) == 1
    assert every.ignored[0] in (toy / "splits" / "crossmodal_train.txt").read_text()
    music = {s: {q.music_id for q in D.AISTPP(toy, s)} for s in D.AIST_SPLITS}
    assert all(music[s] for s in D.AIST_SPLITS)
    assert not (music["train"] & music["test"]) and not (music["train"] & music["val"])
    for q in every:
        assert q.bpm == D.music_bpm(q.music_id) and 80 <= q.bpm <= 135
        assert q.music_path.exists() and q.music_path.stem == q.music_id
        assert q.genre == q.music_id[1:3]
        m = q.load_motion()
        J = forward_kinematics(torch.from_numpy(m.poses), torch.from_numpy(m.trans))[0].numpy()
        assert abs(J[..., 1].min()) < 0.01                         # metres: the scaling was divided out
    # the parent directory works too
    assert len(D.AISTPP(toy.parent, "train")) == len(D.AISTPP(toy, "train"))


def test_missing_music_raises_or_is_skipped_with_a_count(toy, tmp_path):
    root = _copy(toy, tmp_path)
    victim = D.AISTPP(root, "train")[0]
    victim.music_path.unlink()
    with pytest.raises(FileNotFoundError, match=victim.music_id + ".wav"):
        D.AISTPP(root, "train")
    with pytest.warns(UserWarning, match=r"skipped \d+ of \d+ sequences"):
        ds = D.AISTPP(root, "train", on_error="skip")
    assert victim.name in [n for n, _ in ds.skipped] and victim.name not in ds.names


def test_missing_motion_and_bad_names(toy, tmp_path):
    root = _copy(toy, tmp_path)
    q = D.AISTPP(root, "val")[0]
    q.motion_path.unlink()
    with pytest.raises(FileNotFoundError, match="motion file of"):
        D.AISTPP(root, "val")
    (root / "splits" / "crossmodal_test.txt").write_text("not_a_sequence_name\n")
    with pytest.raises(ValueError, match="crossmodal_test.txt.*not an AIST"):
        D.AISTPP(root, "test")
    with pytest.raises(ValueError, match="unknown split"):
        D.AISTPP(root, "training")
    with pytest.raises(FileNotFoundError, match="not an AIST"):
        D.AISTPP(tmp_path, "train")


# ---------------------------------------------------------------- the toy generator

def test_make_toy_dataset_is_deterministic_and_seeded(tmp_path):
    a = D.make_toy_dataset(tmp_path / "a", n=3, seconds=4, seed=11, progress=False)
    b = D.make_toy_dataset(tmp_path / "b", n=3, seconds=4, seed=11, progress=False)
    c = D.make_toy_dataset(tmp_path / "c", n=3, seconds=4, seed=12, progress=False)
    assert _digest(a) == _digest(b)
    assert _digest(a) != _digest(c)


def test_make_toy_dataset_is_atomic(tmp_path, monkeypatch):
    out = tmp_path / "toy"
    D.make_toy_dataset(out, n=2, seconds=3, seed=0, progress=False)
    before = _digest(out)
    with pytest.raises(FileExistsError, match="not empty"):
        D.make_toy_dataset(out, n=2, seconds=3, seed=1, progress=False)
    def boom(*a, **k): raise RuntimeError("interrupted")
    monkeypatch.setattr(D, "toy_dance", boom)
    with pytest.raises(RuntimeError, match="interrupted"):
        D.make_toy_dataset(out, n=2, seconds=3, seed=1, progress=False, overwrite=True)
    assert _digest(out) == before                                  # the old set is untouched
    assert [p.name for p in tmp_path.iterdir()] == ["toy"]         # and no temporary directory is left behind
    with pytest.raises(RuntimeError):
        D.make_toy_dataset(tmp_path / "fresh", n=2, seconds=3, progress=False)
    assert not (tmp_path / "fresh").exists()


def test_make_toy_dataset_overwrite_replaces(tmp_path):
    out = D.make_toy_dataset(tmp_path / "toy", n=2, seconds=3, seed=0, progress=False)
    old = _digest(out)
    D.make_toy_dataset(out, n=2, seconds=3, seed=5, progress=False, overwrite=True)
    assert _digest(out) != old and len(D.AISTPP(out, "all")) == 2


def test_toy_pieces_change_tempo_and_the_dances_follow(tmp_path):
    out = D.make_toy_dataset(tmp_path / "toy", n=4, seconds=24, seed=2, progress=False, dances_per_music=1)
    info = json.loads((out / "toy_info.json").read_text())
    assert (info["tempo_spread"], info["tempo_jump"], info["version"]) == (0.15, 0.5, D.TOY_VERSION)
    assert info["section_bars"] == [1, 3]
    moved = jumped = 0
    for mid, m in info["music"].items():
        length = np.diff(m["beats"]) * m["bpm"] / 60                         # in beats at the id's tempo
        assert np.all((length > 0.5 / 1.15 - 1e-4) & (length < 1.5 / 0.85 + 1e-4)), mid
        moved += np.ptp(length[np.abs(np.log(length)) < 0.2]) > 0.05         # tempo changes
        jumped += np.any(np.abs(np.log(length)) > 0.25)                      # held or cut-short beats
    assert moved >= 3 and jumped >= 3
    for seq in D.AISTPP(out, "all"):                                        # and each dance keeps to its beats
        m = seq.load_motion()
        J = forward_kinematics(torch.from_numpy(m.poses.reshape(-1, 24, 3)), torch.from_numpy(m.trans))[0].numpy()
        beats = np.round(np.array(info["music"][seq.music_id]["beats"]) * 60).astype(int)
        assert D.dance_checks(J, beats)["beat_hits"] >= 0.8, seq.name
    steady = D.make_toy_dataset(tmp_path / "steady", n=2, seconds=8, seed=2, progress=False, tempo_spread=0, tempo_jump=0)
    for m in json.loads((steady / "toy_info.json").read_text())["music"].values():
        np.testing.assert_allclose(np.diff(m["beats"]), 60 / m["bpm"], atol=2e-6)
    with pytest.raises(ValueError, match="tempo_spread"):
        D.make_toy_dataset(tmp_path / "bad", n=2, seconds=3, progress=False, tempo_spread=0.5)
    with pytest.raises(ValueError, match="tempo_jump"):
        D.make_toy_dataset(tmp_path / "bad", n=2, seconds=3, progress=False, tempo_jump=0.6)
    assert not (tmp_path / "bad").exists()


def test_toy_data_dir_is_cached(tmp_path):
    d1 = D.toy_data_dir(n=2, seconds=3, seed=0, cache_dir=tmp_path)
    stamp = (d1 / "toy_info.json").stat().st_mtime_ns
    d2 = D.toy_data_dir(n=2, seconds=3, seed=0, cache_dir=tmp_path)
    assert d1 == d2 and (d2 / "toy_info.json").stat().st_mtime_ns == stamp
    assert D.toy_data_dir(n=2, seconds=3, seed=1, cache_dir=tmp_path) != d1


@pytest.mark.parametrize("bpm", [80, 107, 135])
def test_toy_dances_hit_beats_keep_feet_and_keep_moving(bpm):
    period = 60.0 / bpm
    beats = 0.21 + period * np.arange(int(20 / period))
    for seed in range(3):
        d = D.toy_dance(beats, 1200, seed=seed, loudness=np.linspace(0.2, 1.0, 1200))
        c = D.dance_checks(d.joints, d.beat_frames)
        assert c["beat_hits"] >= 0.8, c
        assert c["slide_mm"] < 1.0, c
        assert abs(c["floor"]) < 0.01, c
        assert c["still_frac"] == 0.0, c
        assert c["contact_frac"] > 0.5, c
        J = forward_kinematics(torch.from_numpy(d.poses), torch.from_numpy(d.trans))[0].numpy()
        np.testing.assert_allclose(J, d.joints, atol=1e-4)


def test_every_move_alone_is_beat_aligned_and_does_not_slide():
    beats = 0.1 + 0.5 * np.arange(40)
    for name in D.MOVES:
        d = D.toy_dance(beats, 1200, seed=4, moves=[name])
        c = D.dance_checks(d.joints, d.beat_frames)
        assert c["beat_hits"] >= 0.75 and c["slide_mm"] < 1.0, (name, c)


def test_louder_music_gives_bigger_moves():
    beats = 0.1 + 0.5 * np.arange(40)
    quiet = D.toy_dance(beats, 1200, seed=7, loudness=np.full(1200, 0.1))
    loud = D.toy_dance(beats, 1200, seed=7, loudness=np.full(1200, 1.0))
    speed = lambda d: np.linalg.norm(np.diff(d.joints, axis=0), axis=-1).mean()
    assert speed(loud) > 1.5 * speed(quiet)


def test_two_dances_to_the_same_music_differ():
    beats = 0.3 + 0.5 * np.arange(40)
    a, b = D.toy_dance(beats, 1200, seed=0), D.toy_dance(beats, 1200, seed=1)
    assert np.abs(a.joints - b.joints).mean() > 0.05
    assert [s[0] for s in a.segments] != [s[0] for s in b.segments]


# ---------------------------------------------------------------- windows

@pytest.mark.parametrize("align", D.MUSIC_ALIGNS)
def test_music_span_covers_the_motion_window(align):
    for s in (30, 77, 400):
        a, b = D.music_span(s, 60, 30, 10, align)
        assert b - a == 60 and a <= s - 30 and b >= s + 10


def test_windows_slice_motion_and_music_consistently(toy, feature_cache):
    ds = D.DanceWindows(toy, "train", cache_dir=feature_cache, progress=False, **TOY)
    T = [len(x) for x in ds.motions]
    assert len(ds) == sum((t - 10 - 30) // 10 + 1 for t in T)
    for i in (0, len(ds) // 2, len(ds) - 1):
        it = ds[i]
        k, s = it["seq"], it["start"]
        np.testing.assert_array_equal(it["past"].numpy(), ds.motions[k][s - 30:s])
        np.testing.assert_array_equal(it["future"].numpy(), ds.motions[k][s:s + 10])
        a, b = D.music_span(s, 60, 30, 10, "end")
        want = np.zeros((60, ds.music_dim), np.float32)
        lo, hi = max(a, 0), min(b, len(ds.music[k]))
        want[lo - a:hi - a] = ds.music[k][lo:hi]
        np.testing.assert_array_equal(it["music"].numpy(), want)
    first = ds[0]                                      # s = 30: the music window starts 20 frames before the song
    assert first["start"] == 30 and first["music"][:20].abs().max() == 0 and first["music"][20:].abs().max() > 0


def test_windows_normalizers_carry_to_other_splits(toy, feature_cache):
    tr = D.DanceWindows(toy, "train", cache_dir=feature_cache, progress=False, **TOY)
    mn, un = tr.fit_normalizers()
    assert mn.dim == 295 and un.dim == tr.music_dim
    X = np.concatenate([tr[i]["future"].numpy() for i in range(len(tr))])
    assert np.abs(X.mean(0)).max() < 0.5
    va = D.DanceWindows(toy, "val", cache_dir=feature_cache, motion_norm=mn, music_norm=un, progress=False, **TOY)
    it = va[0]
    np.testing.assert_allclose(mn.denormalize(it["past"].numpy()), va.motions[0][it["start"] - 30:it["start"]], atol=1e-4)
    batch = next(iter(torch.utils.data.DataLoader(va, batch_size=3)))
    assert batch["music"].shape == (3, 60, va.music_dim) and batch["past"].dtype == torch.float32


def test_short_and_broken_sequences_are_counted(toy, tmp_path, feature_cache):
    with pytest.warns(UserWarning, match="shorter than one window"):
        with pytest.raises(ValueError, match="no usable sequences"):
            D.DanceWindows(toy, "train", music_len=60, past_len=300, future_len=200, feature_set="toy",
                           cache_dir=feature_cache, progress=False)
    root = _copy(toy, tmp_path)
    seqs = D.AISTPP(root, "train")
    bad = seqs[0].motion_path
    obj = pickle.loads(bad.read_bytes()); obj["smpl_poses"][5, 3] = np.nan
    bad.write_bytes(pickle.dumps(obj))
    with pytest.raises(ValueError, match="NaN or inf") as e:
        D.DanceWindows(root, "train", cache_dir=feature_cache, progress=False, **TOY)
    assert str(bad) in str(e.value)
    with pytest.warns(UserWarning, match=f"skipped 1 of {len(seqs)}"):
        ds = D.DanceWindows(root, "train", cache_dir=feature_cache, on_error="skip", progress=False, **TOY)
    assert len(ds.motions) == len(seqs) - 1 and ds.skipped[0][0] == seqs[0].name


def test_window_arguments_are_checked(toy):
    with pytest.raises(ValueError, match="stride must be a positive integer"):
        D.DanceWindows(toy, "train", stride=0, progress=False)
    with pytest.raises(ValueError, match="unknown music_align"):
        D.DanceWindows(toy, "train", music_align="middle", progress=False)


# ---------------------------------------------------------------- phase jitter
def test_retime_interpolates_and_keeps_the_motion_consistent(toy, feature_cache):
    ds = D.DanceWindows(toy, "train", cache_dir=feature_cache, progress=False, **TOY)
    x, sl = ds.motions[0], D.MotionRep().slices
    np.testing.assert_allclose(D.retime(x, np.arange(40, 90)), x[40:90], atol=1e-5)
    np.testing.assert_allclose(D.retime(x, np.arange(40, 90) - 2.0), x[38:88], atol=1e-5)
    y = D.retime(x, np.linspace(40, 60, 50))                          # slow motion: 20 frames read over 50
    pos = y[:, sl["positions"]]
    np.testing.assert_allclose(y[1:, sl["velocities"]], (pos[1:] - pos[:-1]) * 60, atol=1e-4)
    assert np.abs(y[1:, sl["velocities"]]).mean() < 0.6 * np.abs(x[40:60, sl["velocities"]]).mean()
    assert set(np.unique(y[:, sl["contacts"]])) <= {0.0, 1.0}
    np.testing.assert_array_equal(D.retime(x, [-5.0, -4.0]), D.retime(x, [0.0, 0.0]))   # clamped to the clip
    with pytest.raises(ValueError, match="at least 2 frames"): D.retime(x, [3.0])


@pytest.mark.parametrize("delta", [-6.5, 3.0])
def test_jittered_windows_are_off_the_beat_and_catch_up(toy, feature_cache, delta):
    kw = dict(cache_dir=feature_cache, progress=False, **TOY)
    plain = D.DanceWindows(toy, "train", **kw)
    jit = D.DanceWindows(toy, "train", phase_jitter=8, jitter_seed=5, **kw)
    i = len(plain) // 2
    a, b = plain[i], jit[i]
    assert "delta" not in a and -8 <= b["delta"] <= 8
    torch.testing.assert_close(b["music"], a["music"])
    k, s = b["seq"], b["start"]
    want = D.retime(jit.motions[k], D.jitter_times(s, 30, 10, b["delta"]))
    np.testing.assert_allclose(torch.cat([b["past"], b["future"]]).numpy(), want, atol=1e-6)
    # the past is the plain motion shifted by delta; the last future frame is where it always was
    t = D.jitter_times(s, 30, 10, delta)
    np.testing.assert_allclose(t[:30] - np.arange(s - 30, s), delta)
    assert t[-1] == s + 9 and np.all(np.diff(t) > 0)
    nv = D.MotionRep().slices["velocities"].start
    np.testing.assert_allclose(b["future"][-1, :nv].numpy(), a["future"][-1, :nv].numpy(), atol=1e-5)
    # one offset per item and epoch, the same in a second dataset with the same seed, new in the next epoch
    again = D.DanceWindows(toy, "train", phase_jitter=8, jitter_seed=5, **kw)
    assert again[i]["delta"] == b["delta"]
    deltas = np.array([jit[j]["delta"] for j in range(len(jit))])
    assert deltas.std() > 3 and np.abs(deltas).max() <= 8
    jit.set_epoch(1)
    assert not np.allclose([jit[j]["delta"] for j in range(len(jit))], deltas)
    with pytest.raises(ValueError, match="phase_jitter must be in"):
        D.DanceWindows(toy, "train", phase_jitter=10, **kw)



# ---------------------------------------------------------------- hostile pickles: sizes, and fast failure
class _Call:
    "Pickles as a call of `f(*args)` (and a state for BUILD) without calling it."
    def __init__(self, f, *args, state=None): self.f, self.args, self.state = f, args, state
    def __reduce__(self): return (self.f, self.args) if self.state is None else (self.f, self.args, self.state)


def test_crafted_pickles_fail_fast_with_little_memory(tmp_path):
    from numpy.lib.format import dtype_to_descr  # noqa: F401  (numpy present; the reconstruct path below is numpy's own)
    core = "numpy._core" if hasattr(np, "_core") else "numpy.core"
    reco = __import__(f"{core}.multiarray", fromlist=["_reconstruct"])._reconstruct
    tb = 10**12 // 8                                                     # doubles in a terabyte
    raw = {"os.pkl": b"cos\nsystem\n(S'touch /tmp/never-ldd'\ntR.",     # GLOBAL os.system, as a hand-written pickle
           "memo.pkl": b"\x80\x02r\xff\xff\xff\x7f.",                  # LONG_BINPUT with an index of 2**31 (and nothing to put)
           "bytes8.pkl": b"\x80\x04\x8e\x00\x00\x00\x00\x00\x01\x00\x00."}  # BINBYTES8 declaring 2**40 bytes
    for name, blob in raw.items(): (tmp_path / name).write_bytes(blob)
    crafted = {"ndarray.pkl": _Call(np.ndarray, (tb,), "f8"),
               "state.pkl": _Call(reco, np.ndarray, (0,), b"b", state=(1, (tb,), np.dtype("f8"), False, b"")),
               "strides.pkl": _Call(np.ndarray, (tb,), "f8", b"12345678", 0, (0,)),   # a 1 TB view of 8 bytes
               "bytes.pkl": _Call(bytes, 10**12), "bytearray.pkl": _Call(bytearray, 10**12)}
    for name, obj in crafted.items():
        (tmp_path / name).write_bytes(pickle.dumps({"smpl_poses": obj, "smpl_trans": np.zeros((2, 3))}, protocol=4))
    expect = {"os.pkl": "refused: not a pickle of numpy arrays (it asks for 'os.system')",
              "memo.pkl": "not a readable pickle", "bytes8.pkl": "not a readable pickle",
              "ndarray.pkl": "refused: it declares an array of shape (125000000000,) of float64 (931 GiB)",
              "state.pkl": "refused: it declares an array of shape (125000000000,)",
              "strides.pkl": "refused: it declares an array of shape (125000000000,)",
              "bytes.pkl": "refused: it asks for bytes(1000000000000)", "bytearray.pkl": "refused: it asks for bytearray("}
    paths = [tmp_path / n for n in expect]
    res = probe("longdancediff.data.load_aist_motion", paths)
    for p in paths:
        secs, mb, err = res[str(p)]
        assert err is not None and err[0] in ("ValueError", "UnsafePickleError"), (p.name, err)
        assert err[1].startswith(f"{p}: ") and expect[p.name] in err[1], (p.name, err[1])
        assert secs < 10 and mb < 300, (p.name, secs, mb)
    assert not Path("/tmp/never-ldd").exists()


def test_pickle_file_size_is_checked_before_reading(tmp_path):
    f = tmp_path / "big.pkl"
    f.write_bytes(pickle.dumps({"smpl_poses": np.zeros((100, 72))}))
    with pytest.raises(ValueError, match="big.pkl: 0 MB, over the limit of 0 MB"):
        D.safe_pickle_load(f, max_bytes=1000)
    assert D.MAX_PICKLE_BYTES >= 64 << 20                                # real motions (a few MB) load
    with pytest.raises(IsADirectoryError, match="is a directory"):
        D.safe_pickle_load(tmp_path)


def test_a_long_real_sized_motion_loads(tmp_path):
    "Ten minutes at 60 fps in float64, larger than any AIST++ sequence, well inside the limits."
    T = 10 * 60 * 60
    f = tmp_path / "long.pkl"
    f.write_bytes(pickle.dumps({"smpl_poses": np.zeros((T, 72)), "smpl_trans": np.zeros((T, 3)),
                                "smpl_scaling": np.array([90.0]), "smpl_loss": 1.0}, protocol=2))
    m = D.load_aist_motion(f)
    assert m.poses.shape == (T, 24, 3)


# ---------------------------------------------------------------- the toy writer never deletes what it did not make
def test_overwrite_refuses_a_users_directory_and_deletes_nothing(tmp_path):
    home = tmp_path / "home"; (home / "docs").mkdir(parents=True)
    (home / "docs" / "thesis.tex").write_text("years of work"); (home / "notes.txt").write_text("mine")
    before = _digest(home)
    with pytest.raises(FileExistsError, match="does not look like a toy dataset made by make_toy_dataset") as e:
        D.make_toy_dataset(home, n=2, seconds=3, progress=False, overwrite=True)
    assert str(home) in str(e.value)
    assert _digest(home) == before and sorted(p.name for p in tmp_path.iterdir()) == ["home"]


def test_overwrite_refuses_toy_data_with_a_foreign_file(tmp_path):
    out = D.make_toy_dataset(tmp_path / "toy", n=2, seconds=3, progress=False)
    (out / "motions" / "my_own_capture.bvh").write_text("HIERARCHY")
    before = _digest(out)
    with pytest.raises(FileExistsError, match="motions/my_own_capture.bvh"):
        D.make_toy_dataset(out, n=2, seconds=3, seed=1, progress=False, overwrite=True)
    assert _digest(out) == before


def test_toy_writer_fills_an_empty_directory_and_refuses_a_file(tmp_path):
    empty = tmp_path / "empty"; empty.mkdir()
    D.make_toy_dataset(empty, n=2, seconds=3, progress=False)
    assert (empty / D.TOY_MARKER).is_file() and len(D.AISTPP(empty, "all")) == 2
    mask = os.umask(0); os.umask(mask)
    for d in [empty, empty / "motions", empty / "all_musics"]:
        assert d.stat().st_mode & 0o777 == 0o777 & ~mask, oct(d.stat().st_mode)   # not 0700
    assert (empty / "toy_info.json").stat().st_mode & 0o777 == 0o666 & ~mask
    (tmp_path / "file").write_text("x")
    with pytest.raises(NotADirectoryError, match="file: exists and is not a directory"):
        D.make_toy_dataset(tmp_path / "file", n=2, seconds=3, progress=False, overwrite=True)
    (tmp_path / "link").symlink_to(empty)
    with pytest.raises(FileExistsError, match="is a symbolic link"):
        D.make_toy_dataset(tmp_path / "link", n=2, seconds=3, progress=False, overwrite=True)
    assert (empty / D.TOY_MARKER).is_file()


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
    code = (f"from longdancediff.data import make_toy_dataset; "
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
    D.make_toy_dataset(out, n=2, seconds=3, progress=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == [".ldd-toydata-notapid-000000", "toy"]


def test_toy_arguments_are_checked():
    for kw, msg in [(dict(n=0), "n must be an integer in [1, 10000]"), (dict(n=float("nan")), "n must be an integer"),
                    (dict(seconds=float("inf")), "seconds must be a finite number in [2, 600]"),
                    (dict(seed=-1), "seed must be an integer"), (dict(tempo_spread=float("nan")), "tempo_spread must be"),
                    (dict(dances_per_music=0), "dances_per_music must be")]:
        with pytest.raises(ValueError, match=re.escape(msg)):
            D.make_toy_dataset("/nonexistent/never", **{"progress": False, **kw})


# ---------------------------------------------------------------- dataset paths and splits
def test_dataset_paths_name_what_is_wrong(toy, tmp_path):
    with pytest.raises(FileNotFoundError, match="nowhere: no such dataset directory"):
        D.AISTPP(tmp_path / "nowhere")
    (tmp_path / "afile").write_text("x")
    with pytest.raises(NotADirectoryError, match="afile: is a file, expected a dataset directory"):
        D.DanceWindows(tmp_path / "afile", progress=False, **TOY)
    root = _copy(toy, tmp_path)
    (root / "splits" / "crossmodal_val.txt").write_text("# nothing here\n\n")
    with pytest.raises(ValueError, match="crossmodal_val.txt: the split val lists no sequences"):
        D.AISTPP(root, "val")
    (root / "splits" / "crossmodal_test.txt").write_bytes(b"\xff\xfe\x00binary")
    with pytest.raises(ValueError, match="crossmodal_test.txt: not a list of sequence names: not UTF-8"):
        D.AISTPP(root, "test")
    (root / "splits" / "crossmodal_test.txt").unlink(); (root / "splits" / "crossmodal_test.txt").mkdir()
    with pytest.raises(IsADirectoryError, match="crossmodal_test.txt: is a directory"):
        D.AISTPP(root, "test")
    with pytest.raises(NotADirectoryError, match="afile: is a file, expected the music directory"):
        D.AISTPP(root, "train", music_dir=tmp_path / "afile")


def test_sequences_shorter_than_a_window_name_the_file(toy, feature_cache):
    with pytest.warns(UserWarning):
        with pytest.raises(ValueError, match=r"no usable sequences in split 'train'; first: .*\.pkl: \d+ frames .*shorter than one window") as e:
            D.DanceWindows(toy, "train", music_len=60, past_len=3000, future_len=20, feature_set="toy",
                           cache_dir=feature_cache, progress=False)
    assert str(toy) in str(e.value)
    for k, v in [("stride", float("inf")), ("past_len", float("nan")), ("music_len", 10**9)]:
        with pytest.raises(ValueError, match=f"{k} must be a positive integer"):
            D.DanceWindows(toy, "train", progress=False, **{**TOY, k: v})
    with pytest.raises(ValueError, match="phase_jitter must be in"):
        D.DanceWindows(toy, "train", progress=False, phase_jitter=float("nan"), **TOY)
    with pytest.raises(ValueError, match="unknown feature set"):
        D.DanceWindows(toy, "train", progress=False, **{**TOY, "feature_set": "nope"})


def test_normalizer_files_are_checked_before_loading(tmp_path):
    n = D.Normalizer.fit(np.random.default_rng(0).normal(size=(50, 4)))
    p = n.save(tmp_path / "n.npz")
    np.testing.assert_array_equal(D.Normalizer.load(p).mean, n.mean)
    with pytest.raises(FileExistsError, match="n.npz: already exists"):
        n.save(p, overwrite=False)
    np.savez(tmp_path / "other.npz", a=np.zeros(3))
    with pytest.raises(ValueError, match="other.npz: not a normalizer file"):
        D.Normalizer.load(tmp_path / "other.npz")
    huge = tmp_path / "huge.npz"
    import zipfile
    with zipfile.ZipFile(huge, "w") as z:
        with z.open("mean.npy", "w") as fh:
            np.lib.format.write_array_header_1_0(fh, {"descr": "<f8", "fortran_order": False, "shape": (10**10,)})
    with pytest.raises(ValueError, match="huge.npz"):
        D.Normalizer.load(huge)
    np.savez(tmp_path / "nan.npz", mean=np.zeros(3), std=np.ones(3), eps=np.array(np.nan))
    with pytest.raises(ValueError, match="nan.npz: Normalizer eps must be a finite number"):
        D.Normalizer.load(tmp_path / "nan.npz")
    with pytest.raises(IsADirectoryError):
        D.Normalizer.load(tmp_path)
