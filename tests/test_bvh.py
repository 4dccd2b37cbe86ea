"""BVH export and import (longdancediff.bvh): checked against an independent reader, round trips, crafted files."""
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from longdancediff import bvh, viz
from longdancediff.bvh import read_bvh, write_bvh
from longdancediff.skeleton import JOINT_NAMES, SMPL_PARENTS, forward_kinematics

FPS = 60.0


@pytest.fixture(scope="module")
def dance():
    return viz.demo_dance(1.0, fps=FPS, seed=1)


# ---------------------------------------------------------------- BVH

def _rot(axis, deg):
    "Elementary rotation, written out here independently of the module."
    a = math.radians(deg); c, s = math.cos(a), math.sin(a)
    return {"X": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
            "Y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
            "Z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])}[axis]


def _fk_from_pypi_bvh(path):
    "Joint positions (T, J, 3) and names from the independent `bvh` reader, with textbook BVH kinematics."
    pypi_bvh = pytest.importorskip("bvh")
    mocap = pypi_bvh.Bvh(Path(path).read_text())
    names = mocap.get_joints_names()
    frames = np.array(mocap.frames, dtype=np.float64)
    pos, glob, col = {}, {}, 0
    T = mocap.nframes
    out = np.zeros((T, len(names), 3))
    layout = []
    for n in names:
        chans = mocap.joint_channels(n)
        layout.append((n, chans, col)); col += len(chans)
    assert col == frames.shape[1]
    for t in range(T):
        for k, (n, chans, c0) in enumerate(layout):
            off = np.array(mocap.joint_offset(n), dtype=np.float64)
            R, p = np.eye(3), off.copy()
            for i, ch in enumerate(chans):
                v = frames[t, c0 + i]
                if ch.endswith("rotation"): R = R @ _rot(ch[0], v)
                else: p["XYZ".index(ch[0])] = v
            par = mocap.joint_parent(n)
            if par is None: glob[n], pos[n] = R, p
            else:
                glob[n] = glob[par.name] @ R
                pos[n] = pos[par.name] + glob[par.name] @ p
            out[t, k] = pos[n]
    return out, names, mocap


@pytest.mark.parametrize("order, scale", [("ZXY", 1.0), ("XYZ", 1.0), ("ZXY", 100.0)])
def test_bvh_parses_independently_and_reproduces_joints(dance, tmp_path, order, scale):
    short = {k: (v[:24] if isinstance(v, np.ndarray) else v) for k, v in dance.items()}
    path = write_bvh(short, tmp_path / "d.bvh", order=order, scale=scale)
    joints, names, mocap = _fk_from_pypi_bvh(path)
    assert sorted(names) == sorted(JOINT_NAMES) and len(names) == 24
    assert mocap.nframes == 24
    assert abs(mocap.frame_time - 1 / 60) < 1e-7
    assert mocap.joint_channels("pelvis") == ["Xposition", "Yposition", "Zposition"] + [f"{a}rotation" for a in order]
    assert mocap.joint_channels("left_knee") == [f"{a}rotation" for a in order]
    for j, n in enumerate(JOINT_NAMES):                              # the hierarchy is SMPL's
        par = mocap.joint_parent(n)
        assert (par.name if par is not None else None) == (JOINT_NAMES[SMPL_PARENTS[j]] if j else None)
    ours = joints[:, [names.index(n) for n in JOINT_NAMES]] / scale
    np.testing.assert_allclose(ours, short["joints"], atol=1e-4)


def test_bvh_frame_time_and_round_trip(dance, tmp_path):
    d30 = dict(dance, fps=30.0)
    path = write_bvh(d30, tmp_path / "d30.bvh")
    assert "Frame Time: 0.03333333" in path.read_text()
    back = read_bvh(path)
    assert back["names"] == list(JOINT_NAMES) and abs(back["fps"] - 30) < 1e-4
    np.testing.assert_allclose(back["joints"], dance["joints"], atol=1e-4)
    np.testing.assert_allclose(back["trans"], dance["trans"], atol=1e-5)
    J2 = forward_kinematics(torch.from_numpy(back["poses"]), torch.from_numpy(back["trans"]))[0].numpy()
    np.testing.assert_allclose(J2, dance["joints"], atol=1e-4)     # the axis-angle poses read back are the same rotations
    from longdancediff.dance import read_dance
    np.testing.assert_allclose(read_dance(path).joints, dance["joints"], atol=1e-4)     # a BVH file is a dance file


def test_bvh_handles_large_rotations(tmp_path):
    rng = np.random.default_rng(3)
    poses = rng.uniform(-3, 3, size=(30, 24, 3)).astype(np.float32)          # up to ~300 degrees
    trans = rng.normal(size=(30, 3)).astype(np.float32)
    J = forward_kinematics(torch.from_numpy(poses), torch.from_numpy(trans))[0].numpy()
    for order in ("ZXY", "XYZ", "YZX"):
        back = read_bvh(write_bvh({"poses": poses, "trans": trans}, tmp_path / f"{order}.bvh", order=order))
        np.testing.assert_allclose(back["joints"], J, atol=1e-4)


def test_bvh_errors(dance, tmp_path):
    with pytest.raises(ValueError, match="BVH needs joint rotations"):
        write_bvh(dance["joints"], tmp_path / "x.bvh")
    with pytest.raises(ValueError, match="permutation of XYZ"):
        write_bvh(dance, tmp_path / "x.bvh", order="XXY")
    with pytest.raises(TypeError, match="got the path .*; pass the dance itself"):
        write_bvh(str(tmp_path / "d.npz"), tmp_path / "x.bvh")
    with pytest.raises(ValueError, match=r"trans: expected shape \(60, 3\), got \(5, 3\)"):
        write_bvh(dict(poses=dance["poses"], trans=dance["trans"][:5]), tmp_path / "x.bvh")
    with pytest.raises(ValueError, match=r"poses: expected shape \(T, 24, 3\) or \(T, 72\), got \(60, 70\)"):
        write_bvh(dict(poses=np.zeros((60, 70))), tmp_path / "x.bvh")
    with pytest.raises(ValueError, match="poses: contains NaN"):
        write_bvh(dict(poses=np.full((5, 24, 3), np.nan)), tmp_path / "x.bvh")
    with pytest.raises(ValueError, match="fps must be a finite number"):
        write_bvh(dict(dance, fps=np.inf), tmp_path / "x.bvh")
    good = write_bvh(dance, tmp_path / "ok.bvh").read_text()
    (tmp_path / "cut.bvh").write_text(good[: len(good) // 2])
    with pytest.raises(ValueError, match="truncated: the header declares"):
        read_bvh(tmp_path / "cut.bvh")
    (tmp_path / "not.bvh").write_text("hello")
    with pytest.raises(ValueError, match="not a BVH file"):
        read_bvh(tmp_path / "not.bvh")
    with pytest.raises(FileNotFoundError, match="none.bvh: no such file"):
        read_bvh(tmp_path / "none.bvh")
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


@pytest.mark.skipif(__import__("shutil").which("blender") is None, reason="blender is not installed")
def test_blender_imports_our_bvh():
    """Blender (headless, a few seconds) imports the BVH with the right frames, names and joint positions."""
    script = Path(__file__).resolve().parents[1] / "benchmarks" / "perf" / "check_blender_bvh.py"
    r = subprocess.run([sys.executable, str(script), "--quick"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0 and "SUMMARY check_blender_bvh: PASS" in r.stdout, r.stdout[-2000:] + r.stderr[-2000:]


# ---------------------------------------------------------------- hostile input: BVH files
def bvh_text(frames="2", frame_time="0.0333333", motion=("0 0 0 0 0 0 10 20 30", "0.1 0 0 5 0 0 10 20 30"),
             channels="CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation", offset="OFFSET 0 1 0"):
    return "\n".join(["HIERARCHY", "ROOT hips", "{", "  OFFSET 0 0 0", f"  {channels}", "  JOINT spine", "  {",
                      f"    {offset}", "    CHANNELS 3 Zrotation Xrotation Yrotation", "    End Site", "    {",
                      "      OFFSET 0 0.5 0", "    }", "  }", "}", "MOTION", f"Frames: {frames}",
                      f"Frame Time: {frame_time}", *motion]) + "\n"


def test_read_bvh_minimal_file(tmp_path):
    (tmp_path / "ok.bvh").write_text(bvh_text())
    b = read_bvh(tmp_path / "ok.bvh")
    assert b["names"] == ["hips", "spine"] and b["parents"] == [-1, 0] and b["motion"].shape == (2, 9)
    assert b["joints"].shape == (2, 2, 3) and b["fps"] == pytest.approx(30.0, rel=1e-5)
    np.testing.assert_allclose(b["trans"][1], [0.1, 0, 0])
    a = math.radians(5)                   # frame 2: root turned 5 degrees about z, so the 1 m spine leans towards -x
    np.testing.assert_allclose(b["joints"][1, 1], [0.1 - math.sin(a), math.cos(a), 0], atol=1e-6)


@pytest.mark.parametrize("kw,match", [
    (dict(frames="1000000000000"), "truncated: the header declares 1000000000000 frames, the file holds 2 lines"),
    (dict(frames="3"), "truncated: the header declares 3 frames"),
    (dict(frames="1"), "line 20: more lines of motion than the 1 frames"),
    (dict(frames="0"), "line 17: Frames must be a positive integer"),
    (dict(frames="-5"), "line 17: Frames must be a positive integer"),
    (dict(frames="two"), "line 17: Frames must be"),
    (dict(frame_time="0"), "line 18: Frame Time must be"),
    (dict(frame_time="nan"), "line 18: Frame Time must be"),
    (dict(frame_time="-0.01"), "line 18: Frame Time must be"),
    (dict(motion=("0 0 0 0 0 0 10 20 30", "0 0 0 0 0")), "line 20: 5 motion values, expected 9"),
    (dict(motion=("0 0 0 0 0 0 10 20 30", "0 0 0 0 0 0 10 20 30 40")), "line 20: 10 motion values, expected 9"),
    (dict(motion=("0 0 0 0 0 0 10 20 30", "0 nan 0 0 0 0 10 20 30")), "line 20: motion values must be finite"),
    (dict(motion=("0 0 0 inf 0 0 10 20 30", "0 0 0 0 0 0 10 20 30")), "line 19: motion values must be finite"),
    (dict(motion=("0 0 0 1e300 0 0 10 20 30", "0 0 0 0 0 0 10 20 30")), "line 19: motion values must be finite"),
    (dict(motion=("0 0 0 0 0 0 10 20 30", "0 x 0 0 0 0 10 20 30")), "line 20: motion values must be numbers"),
    (dict(channels="CHANNELS 999999999 Xposition"), "line 5: CHANNELS count must be 0 to 6"),
    (dict(channels="CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Wrotation"), "line 5: unknown channel 'Wrotation'"),
    (dict(offset="OFFSET 0 nan 0"), "line 8: OFFSET must be a finite number"),
    (dict(offset="OFFSET 0 1"), "line 9: OFFSET must be a number"),
])
def test_read_bvh_refuses_crafted_files(tmp_path, kw, match):
    (tmp_path / "bad.bvh").write_text(bvh_text(**kw))
    with pytest.raises(ValueError, match="bad.bvh: " + match):
        read_bvh(tmp_path / "bad.bvh")


def test_read_bvh_refuses_malformed_structure(tmp_path):
    good = bvh_text()
    cases = {"no MOTION section": good.replace("MOTION", "MOTON").split("MOTON")[0],
             "line 16: unbalanced braces": good.replace("}\nMOTION", "}\n}\nMOTION"),
             "unbalanced braces in the hierarchy": good.replace("  }\n}\nMOTION", "  }\nMOTION"),
             "line 2: OFFSET outside any joint": good.replace("ROOT hips", "OFFSET 0 0 0\nROOT hips"),
             "line 6: ROOT inside a joint": good.replace("JOINT spine", "ROOT spine"),
             "malformed MOTION header": good.replace("Frame Time:", "Frametime:"),
             "the hierarchy declares no channels": good.replace("CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation", "CHANNELS 0").replace("CHANNELS 3 Zrotation Xrotation Yrotation", "CHANNELS 0")}
    for match, text in cases.items():
        (tmp_path / "bad.bvh").write_text(text)
        with pytest.raises(ValueError, match=match):
            read_bvh(tmp_path / "bad.bvh")
    (tmp_path / "bin.bvh").write_bytes(b"\xff\xfe\x00\x01HIERARCHY")
    with pytest.raises(ValueError, match="bin.bvh: not a BVH file"):
        read_bvh(tmp_path / "bin.bvh")
    (tmp_path / "dir.bvh").mkdir()
    with pytest.raises(IsADirectoryError, match="dir.bvh: is a directory"):
        read_bvh(tmp_path / "dir.bvh")
    (tmp_path / "ok.bvh").write_text(good)
    with pytest.raises(ValueError, match="^scale must be"):
        read_bvh(tmp_path / "ok.bvh", scale=0)


# ---------------------------------------------------------------- writing: overwrite, directories, options
def test_write_bvh_overwrites_only_when_asked(dance, tmp_path):
    path = write_bvh(dance, tmp_path / "d.bvh")
    before = path.read_bytes()
    with pytest.raises(FileExistsError, match="d.bvh: already exists"):
        write_bvh(dance, path, overwrite=False)
    with pytest.raises(IsADirectoryError, match="is a directory"):
        write_bvh(dance, tmp_path)
    with pytest.raises(ValueError, match="^scale must be"):
        write_bvh(dance, tmp_path / "s.bvh", scale=np.nan)
    with pytest.raises(TypeError, match="^order: expected a string"):
        write_bvh(dance, tmp_path / "s.bvh", order=3)
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.bvh"]          # no temporaries left


# ---------------------------------------------------------------- the module boundary
def test_viz_reexports_the_bvh_functions():
    from longdancediff.viz import read_bvh as r, write_bvh as w
    assert w is bvh.write_bvh and r is bvh.read_bvh and viz.to_bvh is bvh.write_bvh and bvh.to_bvh is bvh.write_bvh
    assert {"write_bvh", "to_bvh", "read_bvh", "MAX_BVH_BYTES"} <= set(viz.__all__)
    assert viz.MAX_BVH_JOINTS == bvh.MAX_BVH_JOINTS


def test_bvh_takes_plain_arrays_objects_and_flat_poses(dance, tmp_path):
    "Any mapping or object with poses and trans will do; (T, 72) poses are AIST++'s; no trans means the origin."
    class Obj: poses, trans, fps = dance["poses"], dance["trans"], 30.0
    a = read_bvh(write_bvh(Obj(), tmp_path / "o.bvh"))
    b = read_bvh(write_bvh(dict(poses=dance["poses"].reshape(-1, 72), trans=dance["trans"], fps=30.0), tmp_path / "f.bvh"))
    assert abs(a["fps"] - 30) < 1e-4 and abs(b["fps"] - 30) < 1e-4
    np.testing.assert_allclose(a["joints"], b["joints"], atol=1e-6)
    np.testing.assert_allclose(read_bvh(write_bvh(dict(poses=dance["poses"]), tmp_path / "z.bvh"))["trans"], 0, atol=1e-6)
    assert abs(read_bvh(write_bvh(Obj(), tmp_path / "o.bvh", fps=50))["fps"] - 50) < 1e-3      # the argument wins


def test_bvh_imports_on_its_own_and_writes(tmp_path):
    "bvh imports no later module (the dance reader and viz import it), and write_bvh takes plain arrays."
    code = f"""
import sys, numpy as np
from longdancediff.bvh import write_bvh, read_bvh
later = [m for m in ("dance", "sampling", "metrics", "evaluate", "viz", "cli") if "longdancediff." + m in sys.modules]
assert not later, later
poses = np.zeros((3, 24, 3), np.float32); poses[:, 18, 2] = 0.5; trans = np.array([[0, 0.9, 0]] * 3, np.float32)
back = read_bvh(write_bvh(dict(poses=poses, trans=trans, fps=30.0), {str(tmp_path / "p.bvh")!r}))
assert abs(back["fps"] - 30) < 1e-4 and np.abs(back["poses"] - poses).max() < 1e-5, back["poses"][0, 18]
print("ok")
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and r.stdout.strip() == "ok", r.stderr[-2000:]
