"""The dance container and the one dance reader (`longdancediff.dance`): `Dance`, `Dance.save`, `read_dance` for
.npz / AIST++ .pkl / .bvh / .npy, and `as_dance` for everything the drawing code takes."""
import os, pickle
from pathlib import Path

import numpy as np
import pytest
import torch

from longdancediff.dance import Dance, as_dance, read_dance, joints_from_poses
from longdancediff.skeleton import forward_kinematics

NAN, INF = float("nan"), float("inf")
FPS = 60.0


def idle_motion(frames: int) -> Dance:
    "A still dancer standing at 0.9 m, the stand-in for the sampler's idle seed."
    return Dance(np.zeros((frames, 24, 3)), np.tile([0.0, 0.9, 0.0], (frames, 1)), meta={"source": "idle"})


@pytest.fixture(scope="module")
def dance():
    "One second of sinusoidal rotations with its joints: poses, trans, joints, fps."
    t = np.arange(int(FPS)) / FPS
    poses = (0.3 * np.sin(2 * np.pi * t[:, None, None] + np.arange(72).reshape(24, 3))).astype(np.float32)
    trans = np.stack([0.2 * t, np.full_like(t, 0.9), np.zeros_like(t)], -1).astype(np.float32)
    joints = forward_kinematics(torch.from_numpy(poses), torch.from_numpy(trans))[0].numpy()
    return dict(poses=poses, trans=trans, joints=joints, fps=FPS)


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
    with pytest.raises(ValueError, match=r"poses: expected shape \(T, 24, 3\), got \(5, 72\)"): Dance(np.zeros((5, 72)), np.zeros((5, 3)))
    with pytest.raises(ValueError, match="5 frames of poses but 4"): Dance(np.zeros((5, 24, 3)), np.zeros((4, 3)))
    with pytest.raises(FileNotFoundError, match="no such dance file"): Dance.load(tmp_path / "none.npz")
    np.savez(tmp_path / "other.npz", x=np.zeros(3))
    with pytest.raises(ValueError, match="not a dance file"): Dance.load(tmp_path / "other.npz")
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="junk.npz: not an .npz archive"): Dance.load(tmp_path / "junk.npz")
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


@pytest.mark.parametrize("conv", [lambda a: torch.from_numpy(a), lambda a: torch.from_numpy(a).half(),
                                  lambda a: a.astype(np.float16), lambda a: a.astype(np.float64)])
def test_dance_takes_numpy_or_torch_of_any_float_dtype(conv):
    rng = np.random.default_rng(0)
    p, t = rng.normal(scale=0.3, size=(12, 24, 3)), rng.normal(size=(12, 3))
    d = Dance(conv(p), conv(t))
    assert d.poses.dtype == np.float32 and isinstance(d.joints, np.ndarray) and np.isfinite(d.joints).all()
    np.testing.assert_allclose(d.poses, p, atol=2e-3)


def test_dance_refuses_bad_fields():
    p, t = np.zeros((5, 24, 3)), np.zeros((5, 3))
    for fps in (0, -1, NAN, INF, 1e6):
        with pytest.raises(ValueError, match="fps must be a finite number"): Dance(p, t, fps=fps)
    with pytest.raises(ValueError, match="trans: contains NaN or inf"): Dance(p, np.full((5, 3), INF))
    with pytest.raises(ValueError, match=r"joints: expected shape \(T, 24, 3\)"): Dance(p, t, joints=np.zeros((5, 23, 3)))
    with pytest.raises(ValueError, match="joints: contains NaN"): Dance(p, t, joints=np.full((5, 24, 3), NAN))
    with pytest.raises(TypeError, match="meta must be a dict"): Dance(p, t, meta=[1])
    with pytest.raises(TypeError, match="music must be a path or None"): Dance(p, t, music=3)


def test_save_refuses_non_finite_and_honours_overwrite(tmp_path):
    d = idle_motion(10)
    d.poses[2, 3, 0] = np.nan                                          # changed after it was made
    for name in ("d.npz", "d.pkl"):
        with pytest.raises(ValueError, match=f"{name}: refusing to write this dance: poses: contains NaN"): d.save(tmp_path / name)
    assert list(tmp_path.iterdir()) == []
    e = idle_motion(10); e.meta["x"] = NAN
    with pytest.raises(ValueError, match="meta cannot be written as JSON"): e.save(tmp_path / "e.npz")
    ok = idle_motion(10); ok.save(tmp_path / "ok.npz")
    with pytest.raises(FileExistsError, match="already exists"): ok.save(tmp_path / "ok.npz", overwrite=False)
    ok.save(tmp_path / "ok.npz")                                       # the default replaces, as before
    with pytest.raises(IsADirectoryError, match="is a directory"): ok.save(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ok.npz"]


def test_saved_npz_holds_numbers_and_text_only(tmp_path):
    from longdancediff.files import load_array
    d = idle_motion(10); d.music = "sóng.wav"; d.save(tmp_path / "d.npz")
    arrays = load_array(tmp_path / "d.npz", text=True)                  # the checked reader accepts it, no pickle
    assert all(a.dtype.kind in "biuf" for k, a in arrays.items() if k not in ("music", "meta"))
    assert arrays["music"].dtype.kind == arrays["meta"].dtype.kind == "U"
    e = Dance.load(tmp_path / "d.npz")
    assert e.music == "sóng.wav" and e.meta == d.meta and e.fps == 60.0


def test_npz_with_numpy_strings_loads(tmp_path):
    d = idle_motion(10)
    np.savez(tmp_path / "old.npz", poses=d.poses, trans=d.trans, joints=d.joints, fps=np.float32(50),
             music=np.str_("a.wav"), meta=np.str_('{"seed": 1}'))
    e = Dance.load(tmp_path / "old.npz")
    assert (e.music, e.meta, e.fps) == ("a.wav", {"seed": 1}, 50.0)
    np.savez(tmp_path / "strpose.npz", poses=np.array(["x"] * 3), trans=d.trans)
    with pytest.raises(ValueError, match="strpose.npz: poses holds text"):
        Dance.load(tmp_path / "strpose.npz")


def test_load_refuses_crafted_files_quickly(tmp_path):
    import time, zipfile
    d = idle_motion(10)
    with pytest.raises(IsADirectoryError, match="is a directory"): Dance.load(tmp_path)
    np.savez(tmp_path / "obj.npz", poses=np.array([object()] * 3, dtype=object), trans=d.trans)
    with pytest.raises(ValueError, match="obj.npz"): Dance.load(tmp_path / "obj.npz")
    # a header declaring 10^12 frames in a tiny file
    hdr = {"descr": "<f4", "fortran_order": False, "shape": (10**12, 24, 3)}
    import io
    buf = io.BytesIO(); np.lib.format.write_array_header_1_0(buf, hdr)
    with zipfile.ZipFile(tmp_path / "huge.npz", "w") as zf:
        zf.writestr("poses.npy", buf.getvalue() + b"\0" * 64); zf.writestr("trans.npy", buf.getvalue())
    t0 = time.perf_counter()
    with pytest.raises(ValueError, match="huge.npz"): Dance.load(tmp_path / "huge.npz")
    assert time.perf_counter() - t0 < 2
    np.savez(tmp_path / "meta.npz", poses=d.poses, trans=d.trans, meta=np.str_("[1, 2]"))
    with pytest.raises(ValueError, match="meta.npz: its meta is a JSON list"): Dance.load(tmp_path / "meta.npz")
    np.savez(tmp_path / "bytes.npz", poses=d.poses, trans=d.trans, music=np.array([255, 254], np.uint8))
    with pytest.raises(ValueError, match="bytes.npz: music is not a text"): Dance.load(tmp_path / "bytes.npz")
    np.savez(tmp_path / "text.npz", poses=d.poses, trans=d.trans, extra=np.str_("x"))
    with pytest.raises(ValueError, match="text.npz: extra holds text"): Dance.load(tmp_path / "text.npz")
    np.savez(tmp_path / "fps.npz", poses=d.poses, trans=d.trans, fps=np.array([60.0, 30.0]))
    with pytest.raises(ValueError, match="fps.npz: fps must be one number"): Dance.load(tmp_path / "fps.npz")
    np.savez(tmp_path / "fps0.npz", poses=d.poses, trans=d.trans, fps=np.float64(0))
    with pytest.raises(ValueError, match="fps0.npz: fps must be a finite number"): Dance.load(tmp_path / "fps0.npz")
    np.savez(tmp_path / "short.npz", poses=d.poses, trans=d.trans[:4])
    with pytest.raises(ValueError, match="short.npz: trans: 10 frames of poses but 4"): Dance.load(tmp_path / "short.npz")
    np.save(tmp_path / "bare.npy", d.poses); os.replace(tmp_path / "bare.npy", tmp_path / "bare.npz")
    with pytest.raises(ValueError, match="bare.npz: not an .npz archive"): Dance.load(tmp_path / "bare.npz")


def test_load_pickle_refusals(tmp_path):
    class Evil:
        def __reduce__(self): return (os.system, ("true",))
    with open(tmp_path / "evil.pkl", "wb") as fh: pickle.dump({"smpl_poses": Evil()}, fh)
    with pytest.raises(ValueError, match="evil.pkl"): Dance.load(tmp_path / "evil.pkl")
    bad = dict(smpl_poses=np.full((5, 72), np.nan, np.float32), smpl_trans=np.zeros((5, 3), np.float32),
               smpl_scaling=np.ones(1, np.float32))
    with open(tmp_path / "nan.pkl", "wb") as fh: pickle.dump(bad, fh)
    with pytest.raises(ValueError, match="nan.pkl"): Dance.load(tmp_path / "nan.pkl")



# ---------------------------------------------------------------- inputs

def test_as_dance_accepts_every_form(dance, tmp_path):
    J = dance["joints"]
    class WithJoints:                     # stands in for sampling.Dance: anything with .joints
        joints, fps, music = J, 30, None
    np.savez(tmp_path / "d.npz", poses=dance["poses"], trans=dance["trans"], joints=J, fps=np.float32(FPS),
             music=np.str_(""))
    forms = [J, torch.from_numpy(J), {"joints": J}, {"poses": dance["poses"], "trans": dance["trans"]},
             WithJoints(), tmp_path / "d.npz", str(tmp_path / "d.npz")]
    for f in forms:
        d = as_dance(f)
        np.testing.assert_allclose(d["joints"], J, atol=1e-5)
        assert d["joints"].dtype == np.float32
    assert as_dance(WithJoints())["fps"] == 30.0
    d = as_dance(tmp_path / "d.npz")
    assert d["fps"] == FPS and d["music"] is None and d["name"] == "d" and d["poses"].shape == (len(J), 24, 3)
    flat = as_dance({"poses": dance["poses"].reshape(-1, 72)})      # AIST++-style (T, 72) poses, no trans
    assert flat["poses"].shape == (len(J), 24, 3) and np.allclose(flat["trans"], 0)


@pytest.mark.parametrize("bad, match", [
    (np.zeros((5, 23, 3)), r"expected \(T, 24, 3\)"),
    ({"poses": np.zeros((5, 24, 3)), "trans": np.zeros((4, 3))}, r"expected \(5, 3\)"),
    ({"joints": np.full((5, 24, 3), np.nan)}, "NaN"),
    ({"fps": 60}, "nothing to draw"),
    ({"joints": np.zeros((5, 24, 3)), "fps": 0}, "fps must be a finite number in"),
])
def test_as_dance_rejects_bad_input(bad, match):
    with pytest.raises(ValueError, match=match):
        as_dance(bad)


def test_as_dance_file_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="no.npz: no such dance file"):
        as_dance(tmp_path / "no.npz")
    (tmp_path / "d.txt").write_text("x")
    with pytest.raises(ValueError, match="unknown dance format '.txt'"):
        as_dance(tmp_path / "d.txt")


# ---------------------------------------------------------------- hostile input: dance-like inputs
def test_as_dance_accepts_numpy_and_torch_of_any_float_dtype(dance):
    J = dance["joints"]
    for x in (J.astype(np.float16), J.astype(np.float64), torch.from_numpy(J).half(), torch.from_numpy(J).bfloat16(),
              torch.from_numpy(J).double(), J.tolist()):
        d = as_dance(x)
        assert d["joints"].dtype == np.float32 and d["joints"].shape == J.shape
        np.testing.assert_allclose(d["joints"], J, atol=0.02)
    d = as_dance({"poses": torch.from_numpy(dance["poses"]).half(), "trans": torch.from_numpy(dance["trans"]).double()})
    np.testing.assert_allclose(d["joints"], J, atol=0.02)
    assert as_dance(J, fps=np.float32(30))["fps"] == 30.0 and as_dance({"joints": J, "fps": torch.tensor(25.0)})["fps"] == 25.0


@pytest.mark.parametrize("bad,err,match", [
    (np.zeros((5, 24, 3), dtype=object), TypeError, "dtype object"),
    (np.array([["a"] * 3] * 24), TypeError, "dtype <U1"),
    (torch.zeros(5, 24, 3, dtype=torch.complex64), TypeError, "complex64"),
    (torch.zeros(5, 24, 3, dtype=torch.bool), TypeError, "bool"),
    (5, TypeError, "expected joint positions"),
    ({"joints": [[1, 2], [3]]}, TypeError, "not rectangular"),
    ({"joints": np.zeros((0, 24, 3))}, ValueError, "no frames"),
    ({"joints": np.full((5, 24, 3), 1e9)}, ValueError, r"beyond \+-1e\+06"),
    ({"joints": np.full((5, 24, 3), 1e300)}, ValueError, "NaN or infinite"),
    ({"joints": np.zeros((5, 24, 3)), "fps": np.nan}, ValueError, "fps must be a finite number"),
    ({"joints": np.zeros((5, 24, 3)), "fps": np.inf}, ValueError, "fps must be a finite number"),
    ({"joints": np.zeros((5, 24, 3)), "fps": [30, 60]}, ValueError, "fps must be one number"),
    ({"joints": np.zeros((5, 24, 3)), "fps": "fast"}, ValueError, "fps must be"),
])
def test_as_dance_refuses_hostile_values(bad, err, match):
    with pytest.raises(err, match=match):
        as_dance(bad)


def test_as_dance_refuses_crafted_files(tmp_path):
    with pytest.raises(IsADirectoryError, match="is a directory"):
        as_dance(tmp_path)
    with open(tmp_path / "huge.npz", "wb") as f:
        import zipfile, io
        with zipfile.ZipFile(f, "w") as z:
            buf = io.BytesIO()
            np.lib.format.write_array_header_1_0(buf, {"descr": "<f4", "fortran_order": False, "shape": (10**10, 24, 3)})
            z.writestr("joints.npy", buf.getvalue())
    with pytest.raises(ValueError, match="over the limit"):
        as_dance(tmp_path / "huge.npz")
    np.savez(tmp_path / "obj.npz", joints=np.array([None] * 3, dtype=object))
    with pytest.raises(ValueError, match="refused"):
        as_dance(tmp_path / "obj.npz")
    np.save(tmp_path / "single.npy", np.zeros((3, 24, 3)))
    (tmp_path / "single.npz").write_bytes((tmp_path / "single.npy").read_bytes())
    with pytest.raises(ValueError, match="single.npz: not an .npz archive"):
        as_dance(tmp_path / "single.npz")



# ---------------------------------------------------------------- one reader for every format

def test_read_dance_reads_every_format_to_the_same_body(dance, tmp_path):
    d = Dance(dance["poses"], dance["trans"], music="song.wav")
    d.save(tmp_path / "d.npz"); d.save(tmp_path / "d.pkl"); d.save(tmp_path / "d.bvh")
    np.save(tmp_path / "d.npy", d.joints.reshape(len(d), 72))                  # AIST++-style flat joints
    got = {s: read_dance(tmp_path / f"d{s}") for s in (".npz", ".pkl", ".bvh", ".npy")}
    for s, e in got.items():
        np.testing.assert_allclose(e.joints, d.joints, atol=1e-4, err_msg=s)
        assert len(e) == len(d) and abs(e.fps - FPS) < 1e-3, s
    assert [got[s].has_rotations for s in (".npz", ".pkl", ".bvh", ".npy")] == [True, True, True, False]
    assert got[".npz"].music == "song.wav" and got[".npy"].poses is None and got[".npy"].trans is None
    assert got[".pkl"].meta == {"source": str(tmp_path / "d.pkl")}
    np.testing.assert_allclose(got[".bvh"].poses, d.poses, atol=1e-4)
    e = Dance.load(tmp_path / "d.npz")                                      # the same reader under its old name
    np.testing.assert_array_equal(e.joints, got[".npz"].joints)


def test_read_dance_checks_the_frame_rate(dance, tmp_path):
    Dance(dance["poses"], dance["trans"], fps=30).save(tmp_path / "d30.npz")
    assert read_dance(tmp_path / "d30.npz").fps == 30.0 and read_dance(tmp_path / "d30.npz", fps=30).fps == 30.0
    with pytest.raises(ValueError, match="d30.npz: dance at 30 fps, expected 60 fps; resample it first"):
        read_dance(tmp_path / "d30.npz", fps=60)
    Dance(dance["poses"], dance["trans"]).save(tmp_path / "d.bvh")           # frame time 0.01666667 s: 60 fps within tolerance
    assert abs(read_dance(tmp_path / "d.bvh", fps=60).fps - 60) < 1e-3
    with pytest.raises(ValueError, match="d.bvh: dance at 60 fps, expected 50 fps"): read_dance(tmp_path / "d.bvh", fps=50)
    Dance(dance["poses"], dance["trans"]).save(tmp_path / "d.pkl")           # AIST++ pickles state no rate: the one asked for
    assert read_dance(tmp_path / "d.pkl").fps == 60.0 and read_dance(tmp_path / "d.pkl", fps=30).fps == 30.0
    for bad in (0, NAN, INF, -5):
        with pytest.raises(ValueError, match="fps must be a finite number"): read_dance(tmp_path / "d.pkl", fps=bad)
    with pytest.raises(TypeError, match="path: expected a dance file path"): read_dance(3)


def test_joint_positions_only(dance, tmp_path):
    j = Dance(None, None, dance["joints"], fps=30)
    assert (len(j), j.has_rotations, j.seconds) == (60, False, 2.0) and "joints only" in repr(j)
    assert len(j[10:20]) == 10 and j[10:20].poses is None
    with pytest.raises(ValueError, match="trans: given without poses"): Dance(None, dance["trans"], dance["joints"])
    with pytest.raises(ValueError, match="poses and trans, or joints"): Dance(None, None)
    j.save(tmp_path / "j.npz")
    back = read_dance(tmp_path / "j.npz")
    assert not back.has_rotations and back.fps == 30.0
    np.testing.assert_allclose(back.joints, dance["joints"])
    with np.load(tmp_path / "j.npz") as z: assert "poses" not in z and "trans" not in z
    for suffix in (".pkl", ".bvh"):
        with pytest.raises(ValueError, match="holds only joint positions; .* needs joint rotations"): j.save(tmp_path / f"j{suffix}")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["j.npz"]
    with pytest.raises(ValueError, match="an AIST\\+\\+ motion dict needs joint rotations"): j.to_aist()
    np.save(tmp_path / "j.npy", dance["joints"])
    with pytest.raises(ValueError, match="j.npy: holds only joint positions; a seed needs joint rotations"):
        read_dance(tmp_path / "j.npy").require_rotations("a seed")
    full = Dance(dance["poses"], dance["trans"])
    assert full.require_rotations("a seed") is full


def test_npz_of_joints_only_and_flat_arrays(dance, tmp_path):
    T = len(dance["joints"])
    np.savez(tmp_path / "flat.npz", joints=dance["joints"].reshape(T, 72), fps=60.0)
    np.testing.assert_allclose(read_dance(tmp_path / "flat.npz").joints, dance["joints"])
    np.savez(tmp_path / "aist.npz", poses=dance["poses"].reshape(T, 72), trans=dance["trans"])
    np.testing.assert_allclose(read_dance(tmp_path / "aist.npz").joints, dance["joints"], atol=1e-5)
    np.save(tmp_path / "bad.npy", np.zeros((10, 25, 3)))
    with pytest.raises(ValueError, match=r"bad.npy: joints: expected shape \(T, 24, 3\), got \(10, 25, 3\)"): read_dance(tmp_path / "bad.npy")
    np.savez(tmp_path / "two.npz", a=np.zeros(3), b=np.zeros(3))
    with pytest.raises(ValueError, match="not a dance file: expected 'joints', or 'poses' and 'trans'"): read_dance(tmp_path / "two.npz")
    np.savez(tmp_path / "arr.npz", joints=dance["joints"])
    (tmp_path / "arr.npy").write_bytes((tmp_path / "arr.npz").read_bytes())
    with pytest.raises(ValueError, match="arr.npy: an .npz archive, not a .npy array"): read_dance(tmp_path / "arr.npy")


def test_bvh_of_another_skeleton_is_refused_with_its_shape(tmp_path):
    (tmp_path / "two.bvh").write_text("""HIERARCHY
ROOT hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT spine
  {
    OFFSET 0 0.1 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 0.1 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.0333333
0 0.9 0 0 0 0 0 0 0
0.1 0.9 0 0 0 0 0 0 0
""")
    with pytest.raises(ValueError, match=r"two.bvh: joints: expected shape \(T, 24, 3\), got \(2, 2, 3\)"):
        read_dance(tmp_path / "two.bvh")


def test_as_dance_reads_files_through_read_dance(dance, tmp_path):
    d = Dance(dance["poses"], dance["trans"])
    d.save(tmp_path / "d.pkl"); d.save(tmp_path / "d.bvh"); np.save(tmp_path / "j.npy", d.joints)
    for name in ("d.pkl", "d.bvh", "j.npy"):
        a = as_dance(tmp_path / name)
        np.testing.assert_allclose(a["joints"], d.joints, atol=1e-4)
        assert a["name"] == Path(name).stem and ("poses" in a) == (name != "j.npy")
    assert as_dance(tmp_path / "d.pkl", fps=30)["fps"] == 30.0           # the argument overrides, as for arrays
    assert "poses" not in as_dance(Dance(None, None, d.joints))


def test_joints_from_poses_is_forward_kinematics_in_blocks(dance):
    j = joints_from_poses(dance["poses"], dance["trans"], block=7)
    np.testing.assert_allclose(j, dance["joints"], atol=1e-5)
    with pytest.raises(ValueError, match="block must be an integer"): joints_from_poses(dance["poses"], dance["trans"], block=0)


# ---------------------------------------------------------------- the module graph

def _imports(mod: str) -> tuple[set, list]:
    "The package modules `mod` imports at its top, and the package imports made inside its functions."
    import ast, longdancediff
    tree = ast.parse((Path(longdancediff.__file__).parent / f"{mod}.py").read_text())
    def ours(n):
        if isinstance(n, ast.ImportFrom): return [n.module or ""] if n.level else [n.module] if (n.module or "").startswith("longdancediff") else []
        if isinstance(n, ast.Import): return [a.name for a in n.names if a.name.startswith("longdancediff")]
        return []
    top = {m.split(".")[-1] for n in tree.body for m in ours(n)}
    inner = [m for f in ast.walk(tree) if isinstance(f, (ast.FunctionDef, ast.AsyncFunctionDef)) for n in ast.walk(f) for m in ours(n)]
    return top, inner


def test_readers_import_only_earlier_modules():
    "bvh needs nothing later; dance reads through data and bvh; metrics and evaluate never reach viz or the sampler."
    graph = {m: _imports(m)[0] for m in ("skeleton", "files", "music", "data", "bvh", "dance", "metrics", "evaluate")}
    assert graph["bvh"] <= {"skeleton", "files"}, graph["bvh"]
    assert graph["dance"] <= {"skeleton", "files", "data", "aist", "bvh"}, graph["dance"]
    assert "evaluate" not in graph["metrics"] and "dance" in graph["evaluate"] and "metrics" in graph["evaluate"]
    for m in ("bvh", "dance", "metrics", "evaluate"):
        assert not _imports(m)[1], f"{m} imports package modules inside functions: {_imports(m)[1]}"
    seen, done = set(), set()
    def visit(m, path):                                          # depth-first: a module met again on its own path is a cycle
        assert m not in path, f"import cycle: {' -> '.join(path + [m])}"
        if m in done or m not in graph: return
        for n in graph[m]: visit(n, path + [m])
        done.add(m)
    for m in graph: visit(m, [])
