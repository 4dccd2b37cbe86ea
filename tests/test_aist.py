"""Reading AIST++ safely: restricted unpickling, size checks, motion files, names and the dataset directory.

Failure cases and checks that do not belong in the notebook `02a_aist`."""
import os
import pickle
import subprocess
from pathlib import Path

import numpy as np
from probes import probe
import pytest
import torch

from longdancediff import aist as A
from longdancediff.skeleton import forward_kinematics
from toy_world import copy_dir as _copy, small_toy_set


@pytest.fixture(scope="module")
def toy(tmp_path_factory):
    "A small toy dataset (6 dances of 6 s, 3 music pieces: one each for train, val, test)."
    return small_toy_set(tmp_path_factory)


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
    with pytest.raises(A.UnsafePickleError, match="refused: not a pickle of numpy arrays \\(it asks for '") as e:
        A.safe_pickle_load(f)
    assert isinstance(e.value, ValueError)
    assert str(f) in str(e.value)
    with pytest.raises(A.UnsafePickleError):
        A.load_aist_motion(f)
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
    back = A.safe_pickle_load(f)
    np.testing.assert_array_equal(back["smpl_poses"], obj["smpl_poses"])
    assert back["extra"] == obj["extra"] and back["smpl_loss"] == 0.25
    m = A.load_aist_motion(f)
    np.testing.assert_allclose(m.trans, 0.5)


def test_corrupt_pickle_is_a_clear_error(tmp_path):
    f = tmp_path / "cut.pkl"
    f.write_bytes(pickle.dumps({"smpl_poses": np.zeros((3, 72))})[:40])
    with pytest.raises(ValueError, match="not a readable pickle"):
        A.safe_pickle_load(f)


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
        A.load_aist_motion(f)
    assert str(f) in str(e.value)


# ---------------------------------------------------------------- the AIST++ index on the toy set

def test_loader_reads_the_toy_set(toy):
    every = A.AISTPP(toy, "all")
    assert len(every) == 6 and len(every.ignored) == 1
    assert every.ignored[0] in (toy / "splits" / "crossmodal_train.txt").read_text()
    music = {s: {q.music_id for q in A.AISTPP(toy, s)} for s in A.AIST_SPLITS}
    assert all(music[s] for s in A.AIST_SPLITS)
    assert not (music["train"] & music["test"]) and not (music["train"] & music["val"])
    for q in every:
        assert q.bpm == A.music_bpm(q.music_id) and 80 <= q.bpm <= 135
        assert q.music_path.exists() and q.music_path.stem == q.music_id
        assert q.genre == q.music_id[1:3]
        m = q.load_motion()
        J = forward_kinematics(torch.from_numpy(m.poses), torch.from_numpy(m.trans))[0].numpy()
        assert abs(J[..., 1].min()) < 0.01                         # metres: the scaling was divided out
    # the parent directory works too
    assert len(A.AISTPP(toy.parent, "train")) == len(A.AISTPP(toy, "train"))


def test_missing_music_raises_or_is_skipped_with_a_count(toy, tmp_path):
    root = _copy(toy, tmp_path)
    victim = A.AISTPP(root, "train")[0]
    victim.music_path.unlink()
    with pytest.raises(FileNotFoundError, match=victim.music_id + ".wav"):
        A.AISTPP(root, "train")
    with pytest.warns(UserWarning, match=r"skipped \d+ of \d+ sequences"):
        ds = A.AISTPP(root, "train", on_error="skip")
    assert victim.name in [n for n, _ in ds.skipped] and victim.name not in ds.names


def test_missing_motion_and_bad_names(toy, tmp_path):
    root = _copy(toy, tmp_path)
    q = A.AISTPP(root, "val")[0]
    q.motion_path.unlink()
    with pytest.raises(FileNotFoundError, match="motion file of"):
        A.AISTPP(root, "val")
    (root / "splits" / "crossmodal_test.txt").write_text("not_a_sequence_name\n")
    with pytest.raises(ValueError, match="crossmodal_test.txt.*not an AIST"):
        A.AISTPP(root, "test")
    with pytest.raises(ValueError, match="unknown split"):
        A.AISTPP(root, "training")
    with pytest.raises(FileNotFoundError, match="not an AIST"):
        A.AISTPP(tmp_path, "train")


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
    res = probe("longdancediff.aist.load_aist_motion", paths)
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
        A.safe_pickle_load(f, max_bytes=1000)
    assert A.MAX_PICKLE_BYTES >= 64 << 20                                # real motions (a few MB) load
    with pytest.raises(IsADirectoryError, match="is a directory"):
        A.safe_pickle_load(tmp_path)


def test_a_long_real_sized_motion_loads(tmp_path):
    "Ten minutes at 60 fps in float64, larger than any AIST++ sequence, well inside the limits."
    T = 10 * 60 * 60
    f = tmp_path / "long.pkl"
    f.write_bytes(pickle.dumps({"smpl_poses": np.zeros((T, 72)), "smpl_trans": np.zeros((T, 3)),
                                "smpl_scaling": np.array([90.0]), "smpl_loss": 1.0}, protocol=2))
    m = A.load_aist_motion(f)
    assert m.poses.shape == (T, 24, 3)


# ---------------------------------------------------------------- dataset paths and splits
def test_dataset_paths_name_what_is_wrong(toy, tmp_path):
    with pytest.raises(FileNotFoundError, match="nowhere: no such dataset directory"):
        A.AISTPP(tmp_path / "nowhere")
    (tmp_path / "afile").write_text("x")
    with pytest.raises(NotADirectoryError, match="afile: is a file, expected a dataset directory"):
        A.AISTPP(tmp_path / "afile")
    root = _copy(toy, tmp_path)
    (root / "splits" / "crossmodal_val.txt").write_text("# nothing here\n\n")
    with pytest.raises(ValueError, match="crossmodal_val.txt: the split val lists no sequences"):
        A.AISTPP(root, "val")
    (root / "splits" / "crossmodal_test.txt").write_bytes(b"\xff\xfe\x00binary")
    with pytest.raises(ValueError, match="crossmodal_test.txt: not a list of sequence names: not UTF-8"):
        A.AISTPP(root, "test")
    (root / "splits" / "crossmodal_test.txt").unlink(); (root / "splits" / "crossmodal_test.txt").mkdir()
    with pytest.raises(IsADirectoryError, match="crossmodal_test.txt: is a directory"):
        A.AISTPP(root, "test")
    with pytest.raises(NotADirectoryError, match="afile: is a file, expected the music directory"):
        A.AISTPP(root, "train", music_dir=tmp_path / "afile")


