"""Training windows: the music span, phase jitter and `DanceWindows`.

Failure cases and checks that do not belong in the notebook `02e_windows`."""
import pickle

import numpy as np
import pytest
import torch

from longdancediff import aist as A, data as D, windows as W
from toy_world import copy_dir as _copy, small_toy_set

TOY = dict(music_len=60, past_len=30, future_len=10, stride=10, feature_set="toy")


@pytest.fixture(scope="module")
def toy(tmp_path_factory):
    "A small toy dataset (6 dances of 6 s, 3 music pieces: one each for train, val, test)."
    return small_toy_set(tmp_path_factory)


@pytest.fixture(scope="module")
def feature_cache(tmp_path_factory):
    return tmp_path_factory.mktemp("features")


# ---------------------------------------------------------------- windows

@pytest.mark.parametrize("align", W.MUSIC_ALIGNS)
def test_music_span_covers_the_motion_window(align):
    for s in (30, 77, 400):
        a, b = W.music_span(s, 60, 30, 10, align)
        assert b - a == 60 and a <= s - 30 and b >= s + 10


def test_every_window_carries_the_genre_of_its_sequence_name(toy, feature_cache):
    ds = W.DanceWindows(toy, "train", cache_dir=feature_cache, progress=False, **TOY)
    assert W.GENRE_CODES == tuple(A.AIST_GENRES) and len(W.GENRE_CODES) == 10
    for i in range(len(ds)):
        it = ds[i]
        assert ds.sequences[it["seq"]].name.startswith("g" + W.GENRE_CODES[it["genre"]] + "_")
    batch = torch.utils.data.default_collate([ds[0], ds[len(ds) - 1]])
    assert batch["genre"].dtype == torch.int64 and batch["genre"].shape == (2,)


def test_windows_slice_motion_and_music_consistently(toy, feature_cache):
    ds = W.DanceWindows(toy, "train", cache_dir=feature_cache, progress=False, **TOY)
    T = [len(x) for x in ds.motions]
    assert len(ds) == sum((t - 10 - 30) // 10 + 1 for t in T)
    for i in (0, len(ds) // 2, len(ds) - 1):
        it = ds[i]
        k, s = it["seq"], it["start"]
        np.testing.assert_array_equal(it["past"].numpy(), ds.motions[k][s - 30:s])
        np.testing.assert_array_equal(it["future"].numpy(), ds.motions[k][s:s + 10])
        a, b = W.music_span(s, 60, 30, 10, "end")
        want = np.zeros((60, ds.music_dim), np.float32)
        lo, hi = max(a, 0), min(b, len(ds.music[k]))
        want[lo - a:hi - a] = ds.music[k][lo:hi]
        np.testing.assert_array_equal(it["music"].numpy(), want)
    first = ds[0]                                      # s = 30: the music window starts 20 frames before the song
    assert first["start"] == 30 and first["music"][:20].abs().max() == 0 and first["music"][20:].abs().max() > 0


def test_windows_normalizers_carry_to_other_splits(toy, feature_cache):
    tr = W.DanceWindows(toy, "train", cache_dir=feature_cache, progress=False, **TOY)
    mn, un = tr.fit_normalizers()
    assert mn.dim == 295 and un.dim == tr.music_dim
    X = np.concatenate([tr[i]["future"].numpy() for i in range(len(tr))])
    assert np.abs(X.mean(0)).max() < 0.5
    va = W.DanceWindows(toy, "val", cache_dir=feature_cache, motion_norm=mn, music_norm=un, progress=False, **TOY)
    it = va[0]
    np.testing.assert_allclose(mn.denormalize(it["past"].numpy()), va.motions[0][it["start"] - 30:it["start"]], atol=1e-4)
    batch = next(iter(torch.utils.data.DataLoader(va, batch_size=3)))
    assert batch["music"].shape == (3, 60, va.music_dim) and batch["past"].dtype == torch.float32


def test_short_and_broken_sequences_are_counted(toy, tmp_path, feature_cache):
    with pytest.warns(UserWarning, match="shorter than one window"):
        with pytest.raises(ValueError, match="no usable sequences"):
            W.DanceWindows(toy, "train", music_len=60, past_len=300, future_len=200, feature_set="toy",
                           cache_dir=feature_cache, progress=False)
    root = _copy(toy, tmp_path)
    seqs = A.AISTPP(root, "train")
    bad = seqs[0].motion_path
    obj = pickle.loads(bad.read_bytes()); obj["smpl_poses"][5, 3] = np.nan
    bad.write_bytes(pickle.dumps(obj))
    with pytest.raises(ValueError, match="NaN or inf") as e:
        W.DanceWindows(root, "train", cache_dir=feature_cache, progress=False, **TOY)
    assert str(bad) in str(e.value)
    with pytest.warns(UserWarning, match=f"skipped 1 of {len(seqs)}"):
        ds = W.DanceWindows(root, "train", cache_dir=feature_cache, on_error="skip", progress=False, **TOY)
    assert len(ds.motions) == len(seqs) - 1 and ds.skipped[0][0] == seqs[0].name


def test_window_arguments_are_checked(toy):
    with pytest.raises(ValueError, match="stride must be a positive integer"):
        W.DanceWindows(toy, "train", stride=0, progress=False)
    with pytest.raises(ValueError, match="unknown music_align"):
        W.DanceWindows(toy, "train", music_align="middle", progress=False)


# ---------------------------------------------------------------- phase jitter
def test_retime_interpolates_and_keeps_the_motion_consistent(toy, feature_cache):
    ds = W.DanceWindows(toy, "train", cache_dir=feature_cache, progress=False, **TOY)
    x, sl = ds.motions[0], D.MotionRep().slices
    np.testing.assert_allclose(W.retime(x, np.arange(40, 90)), x[40:90], atol=1e-5)
    np.testing.assert_allclose(W.retime(x, np.arange(40, 90) - 2.0), x[38:88], atol=1e-5)
    y = W.retime(x, np.linspace(40, 60, 50))                          # slow motion: 20 frames read over 50
    pos = y[:, sl["positions"]]
    np.testing.assert_allclose(y[1:, sl["velocities"]], (pos[1:] - pos[:-1]) * 60, atol=1e-4)
    assert np.abs(y[1:, sl["velocities"]]).mean() < 0.6 * np.abs(x[40:60, sl["velocities"]]).mean()
    assert set(np.unique(y[:, sl["contacts"]])) <= {0.0, 1.0}
    np.testing.assert_array_equal(W.retime(x, [-5.0, -4.0]), W.retime(x, [0.0, 0.0]))   # clamped to the clip
    with pytest.raises(ValueError, match="at least 2 frames"): W.retime(x, [3.0])


@pytest.mark.parametrize("delta", [-6.5, 3.0])
def test_jittered_windows_are_off_the_beat_and_catch_up(toy, feature_cache, delta):
    kw = dict(cache_dir=feature_cache, progress=False, **TOY)
    plain = W.DanceWindows(toy, "train", **kw)
    jit = W.DanceWindows(toy, "train", phase_jitter=8, jitter_seed=5, **kw)
    i = len(plain) // 2
    a, b = plain[i], jit[i]
    assert "delta" not in a and -8 <= b["delta"] <= 8
    torch.testing.assert_close(b["music"], a["music"])
    k, s = b["seq"], b["start"]
    want = W.retime(jit.motions[k], W.jitter_times(s, 30, 10, b["delta"]))
    np.testing.assert_allclose(torch.cat([b["past"], b["future"]]).numpy(), want, atol=1e-6)
    # the past is the plain motion shifted by delta; the last future frame is where it always was
    t = W.jitter_times(s, 30, 10, delta)
    np.testing.assert_allclose(t[:30] - np.arange(s - 30, s), delta)
    assert t[-1] == s + 9 and np.all(np.diff(t) > 0)
    nv = D.MotionRep().slices["velocities"].start
    np.testing.assert_allclose(b["future"][-1, :nv].numpy(), a["future"][-1, :nv].numpy(), atol=1e-5)
    # one offset per item and epoch, the same in a second dataset with the same seed, new in the next epoch
    again = W.DanceWindows(toy, "train", phase_jitter=8, jitter_seed=5, **kw)
    assert again[i]["delta"] == b["delta"]
    deltas = np.array([jit[j]["delta"] for j in range(len(jit))])
    assert deltas.std() > 3 and np.abs(deltas).max() <= 8
    jit.set_epoch(1)
    assert not np.allclose([jit[j]["delta"] for j in range(len(jit))], deltas)
    with pytest.raises(ValueError, match="phase_jitter must be in"):
        W.DanceWindows(toy, "train", phase_jitter=10, **kw)


def test_a_dataset_path_that_is_a_file_is_named(tmp_path):
    (tmp_path / "afile").write_text("x")
    with pytest.raises(NotADirectoryError, match="afile: is a file, expected a dataset directory"):
        W.DanceWindows(tmp_path / "afile", progress=False, **TOY)


def test_sequences_shorter_than_a_window_name_the_file(toy, feature_cache):
    with pytest.warns(UserWarning):
        with pytest.raises(ValueError, match=r"no usable sequences in split 'train'; first: .*\.pkl: \d+ frames .*shorter than one window") as e:
            W.DanceWindows(toy, "train", music_len=60, past_len=3000, future_len=20, feature_set="toy",
                           cache_dir=feature_cache, progress=False)
    assert str(toy) in str(e.value)
    for k, v in [("stride", float("inf")), ("past_len", float("nan")), ("music_len", 10**9)]:
        with pytest.raises(ValueError, match=f"{k} must be a positive integer"):
            W.DanceWindows(toy, "train", progress=False, **{**TOY, k: v})
    with pytest.raises(ValueError, match="phase_jitter must be in"):
        W.DanceWindows(toy, "train", progress=False, phase_jitter=float("nan"), **TOY)
    with pytest.raises(ValueError, match="unknown feature set"):
        W.DanceWindows(toy, "train", progress=False, **{**TOY, "feature_set": "nope"})


