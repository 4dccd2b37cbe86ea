"""Tests of long-term sampling (`longdancediff.sampling`): the Dance container, seeds, the chunk loop, memory."""
import os, pickle
from pathlib import Path

import numpy as np
import pytest
import torch

from longdancediff import sampling as S
from longdancediff.sampling import Dance, DanceModel, DanceSampler, generate, idle_motion, chunk_starts
from longdancediff.model import Config, Denoiser
from longdancediff.data import Normalizer


@pytest.fixture(scope="module", autouse=True)
def one_thread():
    "Tiny models run fastest on one thread, and the test machine is shared."
    n = torch.get_num_threads(); torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def identity():
    "A normalizer that changes nothing (the tests use an untrained model: only the mechanics matter)."
    return Normalizer(np.zeros(295), np.ones(295))


@pytest.fixture(scope="module")
def toy():
    torch.manual_seed(0)
    c = Config.preset("toy", sample_steps=3)
    return DanceModel(Denoiser(c).eval(), identity())


def music(c, seconds, seed=0):
    return np.random.default_rng(seed).normal(size=(int(seconds * c.fps), c.music_dim)).astype(np.float32)


# ---------------------------------------------------------------- Dance

def test_dance_npz_roundtrip(tmp_path):
    rng = np.random.default_rng(1)
    d = Dance(rng.normal(size=(30, 24, 3)), rng.normal(size=(30, 3)), fps=30, music="x.wav", meta={"a": [1, 2]})
    d.save(tmp_path / "d.npz")
    e = Dance.load(tmp_path / "d.npz")
    np.testing.assert_allclose(e.joints, d.joints); assert (e.fps, e.music, e.meta) == (30.0, "x.wav", {"a": [1, 2]})
    with np.load(tmp_path / "d.npz", allow_pickle=False) as z:        # readable without pickle, shapes as documented
        assert z["poses"].shape == (30, 24, 3) and z["trans"].shape == (30, 3) and z["joints"].shape == (30, 24, 3)


def test_dance_aist_pickle_format(tmp_path):
    d = idle_motion(40)
    d.save(tmp_path / "d.pkl")
    with open(tmp_path / "d.pkl", "rb") as fh: m = pickle.load(fh)
    assert set(m) == {"smpl_poses", "smpl_trans", "smpl_scaling"}
    assert m["smpl_poses"].shape == (40, 72) and m["smpl_trans"].shape == (40, 3) and m["smpl_scaling"].tolist() == [1.0]
    np.testing.assert_allclose(m["smpl_poses"].reshape(40, 24, 3), d.poses)


def test_dance_pickle_loads_back_through_the_safe_loader(tmp_path):
    d = idle_motion(40); d.save(tmp_path / "d.pkl")
    e = Dance.load(tmp_path / "d.pkl")
    np.testing.assert_allclose(e.joints, d.joints, atol=1e-5)


def test_dance_rejects_bad_input(tmp_path):
    with pytest.raises(ValueError, match="expected .T, 24, 3."): Dance(np.zeros((5, 72)), np.zeros((5, 3)))
    with pytest.raises(ValueError, match="5 frames of poses but 4"): Dance(np.zeros((5, 24, 3)), np.zeros((4, 3)))
    with pytest.raises(FileNotFoundError, match="no such dance file"): Dance.load(tmp_path / "none.npz")
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(ValueError, match="not a dance file"): Dance.load(tmp_path / "other.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="cannot read"): Dance.load(tmp_path / "junk.npz")
    with pytest.raises(ValueError, match="use .npz or .pkl"): idle_motion(5).save(tmp_path / "d.csv")


def test_saved_files_are_ordinary_files(tmp_path):
    "Written through a private temporary file, but the result gets the usual permissions (umask applies)."
    import stat
    umask = os.umask(0); os.umask(umask)
    for suffix in (".npz", ".pkl"):
        p = idle_motion(5).save(tmp_path / f"d{suffix}")
        assert stat.S_IMODE(p.stat().st_mode) == 0o666 & ~umask


def test_save_is_atomic(tmp_path, monkeypatch):
    "An interrupted write leaves neither a partial file nor a temporary one."
    d = idle_motion(10)
    def boom(*a, **k): raise KeyboardInterrupt
    monkeypatch.setattr(np, "savez", boom)
    with pytest.raises(KeyboardInterrupt): d.save(tmp_path / "d.npz")
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------- seeds and schedule

def test_idle_seed_stands_on_the_floor():
    d = idle_motion(120)
    assert abs(d.joints[:, [7, 8, 10, 11], 1].min()) < 1e-5
    assert np.abs(np.diff(d.joints, axis=0)).max() < 0.01


def test_chunk_schedule_covers_exactly_the_dance():
    for n, K, F, keep in [(100, 30, 10, False), (95, 30, 10, True), (1, 30, 10, False), (1201, 120, 20, True)]:
        s = chunk_starts(n, K, F, keep)
        covered = np.zeros(n, bool)
        for a in s: covered[a:a + F] = True
        assert covered[K if keep else 0:].all() and (not keep or not covered[:K].any())
        assert s[-1] < n <= s[-1] + F


# ---------------------------------------------------------------- generation

def test_length_is_exact_for_any_seconds(toy):
    c = toy.config
    for sec, keep in [(1.0, False), (1.05, False), (2.0, True), (0.6 + 1 / 60, True)]:
        d = generate(toy, music(c, 3), seconds=sec, keep_seed=keep)
        assert len(d) == round(sec * c.fps) and np.isfinite(d.joints).all()
    d = generate(toy, music(c, 1.5))                                # default: the whole music
    assert len(d) == 90 and d.meta["chunk"] == c.future_len and d.meta["chunk_offset"] == 0


def test_too_long_or_wrong_music_is_refused(toy):
    c = toy.config
    with pytest.raises(ValueError, match="cannot make a 5.00 s dance"): generate(toy, music(c, 2), seconds=5)
    with pytest.raises(ValueError, match=r"needs \(N, 16\)"): generate(toy, np.zeros((100, 7), np.float32))
    with pytest.raises(FileNotFoundError, match="no such music file"): generate(toy, "/no/such/music.wav")
    with pytest.raises(TypeError, match="needs a DanceModel"): generate(toy.model, music(c, 1))


def test_keep_seed_puts_the_seed_first(toy):
    c = toy.config
    seed = idle_motion(c.past_len + 15)
    d = generate(toy, music(c, 2), seed_motion=seed, keep_seed=True)
    np.testing.assert_allclose(d.poses[:c.past_len], seed.poses[-c.past_len:])
    assert d.meta["chunk_offset"] == c.past_len


def test_short_seed_is_refused(toy):
    with pytest.raises(ValueError, match="at least past_len"):
        generate(toy, music(toy.config, 1), seed_motion=idle_motion(5))


def test_seeded_and_reproducible(toy):
    c = toy.config
    m = music(c, 1)
    a, b, other = generate(toy, m, seed=3), generate(toy, m, seed=3), generate(toy, m, seed=4)
    np.testing.assert_array_equal(a.poses, b.poses)
    assert np.abs(a.poses - other.poses).max() > 1e-3


def test_batch_equals_one_by_one(toy):
    "Each dance of a batch draws its own noise: batching does not change the dances."
    c = toy.config
    ms = [music(c, 1, seed=0), music(c, 1.5, seed=1)]
    batch = generate(toy, ms, seed=[5, 6])
    assert [len(d) for d in batch] == [60, 90]
    for m, s, d in zip(ms, [5, 6], batch):
        alone = generate(toy, m, seed=s)
        np.testing.assert_allclose(d.poses, alone.poses, atol=1e-4)
        assert d.meta["seed"] == s


def test_ddpm_and_guidance(toy):
    c = toy.config
    d = generate(toy, music(c, 0.5), sampler="ddpm")
    assert len(d) == 30 and d.meta["steps"] == c.T and np.isfinite(d.poses).all()
    with pytest.raises(ValueError, match="cond_drop_prob > 0"): generate(toy, music(c, 0.5), guidance=2.0)
    with pytest.raises(ValueError, match="unknown sampler"): generate(toy, music(c, 0.5), sampler="euler")
    cfg = DanceModel(Denoiser(Config.preset("toy", sample_steps=2, cond_drop_prob=0.1)).eval(), identity())
    g = generate(cfg, music(c, 0.5), guidance=2.0)
    assert np.isfinite(g.poses).all() and g.meta["guidance"] == 2.0


def test_state_does_not_grow_with_length(toy):
    "What the loop carries between chunks is the same for a 2 s and a 2 min dance; only the outputs grow."
    c = toy.config
    mk = lambda sec: DanceSampler(toy.model, toy.motion_norm, None, [music(c, sec)], [int(sec * c.fps)], [0],
                                  [idle_motion(c.past_len)])
    short, long = mk(2), mk(120)
    assert short.state_nbytes() == long.state_nbytes()
    for _ in range(3): short.step(); long.step()
    assert short.state_nbytes() == long.state_nbytes()
    assert tuple(long.past.shape) == (1, c.past_len, c.motion_dim)
    assert long.poses.nbytes == 60 * short.poses.nbytes                # the output is the only thing that scales


def test_chunks_continue_the_past(toy):
    "The past of chunk k+1 ends with chunk k exactly as the network made it."
    c = toy.config
    ds = DanceSampler(toy.model, toy.motion_norm, None, [music(c, 1)], [60], [0], [idle_motion(c.past_len)])
    ds.step(); before = ds.past.clone()
    ds.step()
    torch.testing.assert_close(ds.past[:, :-c.future_len], before[:, c.future_len:])
