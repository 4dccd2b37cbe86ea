"""Metrics: vectorized versions against the loop oracles, calibration of the freezing rate, failure
cases, and `evaluate_dirs` end to end on temporary directories in every supported format."""
import argparse, csv, json, os, pickle, warnings
from pathlib import Path

import numpy as np
import pytest
import torch

from longdancediff import metrics as M
from longdancediff.skeleton import forward_kinematics, rest_joints


def random_walk(T, seed):
    return np.random.default_rng(seed).normal(scale=0.01, size=(T, 24, 3)).cumsum(0) + rest_joints()


def motions(T=200):
    return {"random walk": random_walk(T, 0), "random walk 2": random_walk(T, 7),
            "dance": M.procedural_dance("dance", T, seed=2), "sway": M.procedural_dance("sway", T),
            "hold + jitter": M.procedural_dance("hold", T, jitter_mm=1, seed=3),
            "fast random": np.random.default_rng(5).normal(scale=0.3, size=(T, 24, 3))}


def beats(T, step=30, offset=0):
    f = np.zeros((T, 438), np.float32)
    f[offset::step, M.BEAT_COLUMN] = 1
    return f


# ---------------------------------------------------------------- vectorized == loops
@pytest.mark.parametrize("name", list(motions()))
@pytest.mark.parametrize("accel", ["reference", "corrected"])
def test_kinetic_features_match_loop(name, accel):
    j = M.prepare_dance(motions()[name], None)
    np.testing.assert_allclose(M.kinetic_features(j, accel=accel), M.kinetic_features_loop(j, accel=accel), rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("T", [3, 4, 5, 6, 11])
def test_kinetic_features_match_loop_on_tiny_sequences(T):
    # the windows are clipped at both ends: for very short dances every frame is an edge case
    j = random_walk(T, T)
    for accel in ("reference", "corrected"):
        np.testing.assert_allclose(M.kinetic_features(j, accel=accel), M.kinetic_features_loop(j, accel=accel), rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("name", list(motions()))
def test_geometric_features_match_loop(name):
    j = M.prepare_dance(motions()[name], None)
    np.testing.assert_array_equal(M.geometric_features(j), M.geometric_features_loop(j))


@pytest.mark.parametrize("name", list(motions()))
def test_other_metrics_match_loops(name):
    j = M.prepare_dance(motions()[name], None)
    music = beats(len(j), offset=4)
    for avg in ("music", "motion"):
        np.testing.assert_allclose(M.beat_align(j, music, avg), M.beat_align_loop(j, music, avg), rtol=1e-9)
    assert M.freezing_rate(j) == M.freezing_rate_loop(j)
    np.testing.assert_allclose(M.pfc(j), M.pfc_loop(j), rtol=1e-6)
    try: fs = M.foot_sliding(j)
    except ValueError:                                              # no foot contact: the oracle refuses too
        with pytest.raises(ValueError, match="no foot joint touches the floor"): M.foot_sliding_loop(j)
    else: np.testing.assert_allclose(fs, M.foot_sliding_loop(j), rtol=1e-6)
    for chunk, off in ((20, None), (20, 120), (7, 3)):
        np.testing.assert_allclose(M.boundary_jerk(j, chunk, off), M.boundary_jerk_loop(j, chunk, off), rtol=1e-6)


def test_diversity_matches_loop():
    rng = np.random.default_rng(0)
    x, ref = rng.normal(size=(12, 72)), rng.normal(size=(30, 72)) * 3 + 1
    np.testing.assert_allclose(M.diversity(x, ref), M.diversity_loop(x, ref), rtol=1e-9)


def test_batched_features_equal_per_dance():
    js = np.stack([M.prepare_dance(M.procedural_dance("dance", 200, seed=s), None) for s in range(3)])
    k, g = M.kinetic_features(js), M.geometric_features(js)
    assert k.shape == (3, 72) and g.shape == (3, 32)
    for i in range(3):
        np.testing.assert_array_equal(k[i], M.kinetic_features(js[i]))
        np.testing.assert_array_equal(g[i], M.geometric_features(js[i]))
    assert M.geometric_features(js, per_frame=True).shape == (3, 199, 32)


# ---------------------------------------------------------------- known answers
def test_kinetic_known_answers():
    T = 100
    glide = rest_joints() + np.arange(T)[:, None, None] / 60 * np.array([3.0, -2.0, 4.0])
    k = M.kinetic_features(glide).reshape(24, 3)
    np.testing.assert_allclose(k[:, 0], 25.0, rtol=1e-5)        # |(3, 4)|^2
    np.testing.assert_allclose(k[:, 1], 4.0, rtol=1e-5)
    assert M.kinetic_features_corrected(glide).reshape(24, 3)[:, 2].max() < 1e-3
    # the quirk: a body at rest 1 m from the origin "spends" 59 * 60 = 3540 per joint
    still = np.zeros((T, 24, 3)) + np.array([0.0, 1.0, 0.0])
    np.testing.assert_allclose(M.kinetic_features(still).reshape(24, 3)[:, 2], 3540.0, rtol=1e-5)
    assert M.kinetic_features_corrected(still).max() == 0.0


def test_geometric_feature_table_is_the_benchmarks():
    assert len(M.GEOMETRIC_FEATURES) == 32
    # the lengths from the rest-pose points of reference-facts section 4
    ls, le, rs = np.array([0.199113488, 0.236807942, -0.0180702247]), np.array([0.454445392, 0.221158922, -0.0410167128]), \
        np.array([-0.191692337, 0.236928746, -0.0123055102])
    lh, rh = np.array([0.0564076714, -0.323069185, 0.0109197125]), np.array([-0.0624834076, -0.331302464, 0.0150412619])
    np.testing.assert_allclose([M.HL, M.SW, M.HW], [np.linalg.norm(ls - le), np.linalg.norm(ls - rs), np.linalg.norm(lh - rh)], rtol=1e-12)
    np.testing.assert_allclose([M.HL, M.SW, M.HW], [0.256838, 0.390848, 0.119247], atol=1e-6)
    assert M.GEOMETRIC_FEATURES[28] == ("angle", ("neck", "root", "zero", "y_unit"), (70.0, 110.0))
    assert M.GEOMETRIC_FEATURES[31][0] == "fast" and M.GEOMETRIC_FEATURES[31][1] == ("root",)
    np.testing.assert_allclose(M.GEOMETRIC_FEATURES[29][2], -1.2 * M.HL)


def test_fid_and_diversity_known_answers():
    rng = np.random.default_rng(1)
    gt = rng.normal(size=(500, 4))
    assert abs(M.fid(gt, gt)) < 1e-6
    shifted = gt.copy(); shifted[:, 0] += 2 * gt[:, 0].std()
    np.testing.assert_allclose(M.fid(shifted, gt), 4.0, rtol=1e-6)
    np.testing.assert_allclose(M.diversity(np.array([[0.0, 0], [3, 4]])), 5.0)
    # normalization uses the ground truth's population std
    np.testing.assert_allclose(M.diversity(np.array([[0.0], [2.0]]), np.array([[0.0], [4.0]])), 1.0, rtol=1e-9)


def test_fid_warns_on_constant_ground_truth_dimension():
    gt = np.random.default_rng(0).normal(size=(10, 3)); gt[:, 1] = 0.5
    pred = gt + 0.1
    with pytest.warns(UserWarning, match="constant in the ground truth"):
        big = M.fid(pred, gt)
    assert big > 1e10                                               # the reference behaviour: divided by 1e-10
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert M.fid(pred, gt, norm_eps=0.01) < 1e3


def test_beat_align_known_answers():
    d = M.procedural_dance("dance", 600)
    kb, n = M.motion_beats(d)
    assert n == 599
    assert M.beat_align(d, kb) == 1.0                               # music beats exactly on kinematic beats
    np.testing.assert_allclose(M.beat_align(d, kb[:1] + 3), np.exp(-9 / 18))
    assert M.beat_align(d, beats(600)) > 0.9
    assert M.beat_align(d, beats(600, offset=15)) < 0.1
    # beats beyond the speed curve (T - 1 frames) do not count
    np.testing.assert_allclose(M.beat_align(d, np.array([kb[0], 599, 650])), 1.0)
    with pytest.raises(ValueError, match="no music beats"):
        M.beat_align(d, np.array([700]))
    with pytest.raises(ValueError, match="integer beat frames"):
        M.beat_align(d, np.zeros(600))
    assert M.beat_align(np.zeros((600, 24, 3)), beats(600)) == 0.0  # never pauses, never moves: no kinematic beat


def test_pfc_foot_sliding_boundary_jerk_known_answers():
    T = 200
    stand = np.broadcast_to(rest_joints(), (T, 24, 3)).astype(np.float64)
    assert M.pfc(stand) == 0.0 and M.foot_sliding(stand) == 0.0
    glide = stand + np.arange(T)[:, None, None] * np.array([0.0, 0, 0.003])
    np.testing.assert_allclose(M.foot_sliding(glide), 3.0, rtol=1e-9)
    with pytest.raises(ValueError, match="no foot joint touches the floor"):
        M.foot_sliding(glide, floor=-10.0)                          # far above the floor: no contact, no sliding to measure
    d = M.procedural_dance("dance", 600).astype(np.float64)
    seams = d.copy()
    for s in range(20, 600, 20): seams[s:] += 0.01
    assert 0.8 < M.boundary_jerk(d, 20) < 1.25 < 5 < M.boundary_jerk(seams, 20)
    ratio, at, inside = M.boundary_jerk(seams, 20, return_parts=True)
    np.testing.assert_allclose(ratio, at / inside)
    with pytest.raises(ValueError, match="boundary and interior"):
        M.boundary_jerk(d[:10], 20)


# ---------------------------------------------------------------- freezing calibration
def test_freezing_calibration():
    for s in range(10):
        assert M.freezing_rate(M.procedural_dance("hold", 1200, seed=s, jitter_mm=1.0)) == 1.0
        assert M.freezing_rate(M.procedural_dance("dance", 1200, seed=s)) == 0.0
    assert M.freezing_rate(M.procedural_dance("hold", 1200)) == 1.0
    assert M.freezing_rate(M.procedural_dance("sway", 1200)) == 0.0
    for bpm in (80.0, 100.0, 135.0):                                # the sway lasts 4 beats: slower at 80 bpm
        assert M.freezing_rate(M.procedural_dance("sway", 1200, bpm=bpm)) == 0.0
    half = M.procedural_dance("dance", 1200, seed=1)
    half[600:] = half[599]
    assert M.freezing_rate(half) == 0.5
    # thresholds are arguments: a huge pose threshold freezes the sway only if translation is also allowed
    sway = M.procedural_dance("sway", 1200)
    assert M.freezing_rate(sway, pose_mm=100.0) == 0.0
    assert M.freezing_rate(sway, pose_mm=100.0, trans_mm=100.0) == 1.0
    assert M.freezing_rate(np.zeros((119, 24, 3)), per_window=True).shape == (1,)   # a partial tail is not counted
    with pytest.raises(ValueError, match="at least 60"):
        M.freezing_rate(np.zeros((59, 24, 3)))


# ---------------------------------------------------------------- evaluate: inputs and errors
def small_sets(n=4, T=240):
    pred = [M.procedural_dance("dance", T, seed=10 + s) for s in range(n)]
    gt = [M.procedural_dance("dance", T, seed=s) for s in range(n)]
    return pred, gt


def test_evaluate_row_and_options():
    pred, gt = small_sets()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = M.evaluate(pred, gt, [beats(240)] * 4, n_frames=240, chunk=20)
        r2 = M.evaluate(np.stack(pred), np.stack(gt).reshape(4, 240, 72), n_frames=240, seconds=99)
    assert set(M.TABLE_KEYS) <= set(r)
    assert r["n_frames"] == 240 and r["n_pred"] == 4 and r["BeatAlign"] > 0.8 and r["Freezing"] == 0.0
    assert r2["BeatAlign"] is None and r2["BoundaryJerk"] is None
    assert r2["FID_k"] == pytest.approx(r["FID_k"]) and r2["Dist_g"] == pytest.approx(r["Dist_g"])
    # seconds * fps sets the length when n_frames is not given
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert M.evaluate(pred, gt, seconds=2.0)["n_frames"] == 120
        assert M.evaluate(pred, gt, seconds=2.0, fps=30.0)["n_frames"] == 60
    # the evaluation translates frame 0's root to the origin: moving a whole dance changes nothing
    moved = [p + np.array([5.0, 1.0, -3.0]) for p in pred]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r3 = M.evaluate(moved, gt, [beats(240)] * 4, n_frames=240, chunk=20)
    for k in M.TABLE_KEYS:
        assert r3[k] == pytest.approx(r[k], rel=1e-4), k


@pytest.mark.filterwarnings("ignore:feature dimensions")
def test_evaluate_failures():
    pred, gt = small_sets()
    with pytest.raises(ValueError, match="at least 2 dances"):
        M.evaluate(pred[:1], gt, n_frames=240)
    with pytest.raises(ValueError, match="at least 2 dances"):
        M.evaluate(pred, gt[:1], n_frames=240)
    bad = [p.copy() for p in pred]; bad[2][17, 5, 1] = np.nan
    with pytest.raises(ValueError, match="generated dance 2: 1 non-finite.*frame 17"):
        M.evaluate(bad, gt, n_frames=240)
    with pytest.raises(ValueError, match=r"shape \(240, 23, 3\)"):
        M.evaluate([p[:, :23] for p in pred], gt, n_frames=240)
    with pytest.raises(ValueError, match="shorter than the evaluation length of 1200"):
        M.evaluate(pred, gt)
    short = pred[:3] + [pred[3][:200]]
    with pytest.raises(ValueError, match=r"generated dance 3 \(200 frames\)"):
        M.evaluate(short, gt, n_frames=240)
    with pytest.warns(UserWarning, match="evaluating every dance at 200 frames"):
        assert M.evaluate(short, gt, n_frames=240, allow_short=True)["n_frames"] == 200
    with pytest.raises(ValueError, match="3 music inputs for 4"):
        M.evaluate(pred, gt, [beats(240)] * 3, n_frames=240)
    with pytest.raises(ValueError, match="freezing rate needs at least 60"):
        M.evaluate([p[:50] for p in pred], gt, n_frames=50)
    with pytest.raises(ValueError, match="accel"):
        M.evaluate(pred, gt, n_frames=240, accel="fixed")


# ---------------------------------------------------------------- files
def fk(poses, trans):
    return forward_kinematics(torch.as_tensor(poses, dtype=torch.float64), torch.as_tensor(trans, dtype=torch.float64))[0].numpy()


def write_dirs(root: Path, n=4, T=240, music="npy"):
    rng = np.random.default_rng(0)
    for d in ("pred", "gt", "music"): (root / d).mkdir(parents=True, exist_ok=True)
    truth = {"pred": [], "gt": []}
    for s in range(n):
        poses = rng.normal(scale=0.2, size=(T, 24, 3)).cumsum(0) * 0.05
        trans = np.stack([0.3 * np.sin(np.arange(T) / 30 + s), 0.05 * np.cos(np.arange(T) / 9), 0.01 * np.arange(T)], -1)
        j = fk(poses, trans)
        name = f"gen_mBR{s}_{s:02d}"
        if s % 2: np.save(root / "pred" / f"{name}.npy", j.reshape(T, 72).astype(np.float32))
        else: np.savez(root / "pred" / f"{name}.npz", poses=poses.astype(np.float32), trans=trans.astype(np.float32), fps=60.0)
        truth["pred"].append(j)
        gpose = rng.normal(scale=0.2, size=(T, 72)).cumsum(0) * 0.05
        scale = 90.0 + s
        with open(root / "gt" / f"gBR_sBM_cAll_d0{s}_mBR{s}_ch0{s}.pkl", "wb") as f:
            pickle.dump({"smpl_poses": gpose, "smpl_trans": trans * scale, "smpl_scaling": np.array([scale]),
                         "smpl_loss": np.float64(0.5)}, f)
        truth["gt"].append(fk(gpose.reshape(T, 24, 3), trans))
        if music == "npy": np.save(root / "music" / f"mBR{s}.npy", beats(T, step=20 + 5 * s))
    return truth


def test_load_dance_formats(tmp_path):
    truth = write_dirs(tmp_path)
    pred_files, gt_files = M.list_dances(tmp_path / "pred"), M.list_dances(tmp_path / "gt")
    assert [f.suffix for f in pred_files] == [".npz", ".npy", ".npz", ".npy"]
    for f, j in zip(pred_files, truth["pred"]):
        np.testing.assert_allclose(M.load_dance(f), j, atol=1e-5)   # .npz via FK of poses + trans, .npy as (T, 72)
    for f, j in zip(gt_files, truth["gt"]):
        np.testing.assert_allclose(M.load_dance(f), j, atol=1e-6)   # translation = smpl_trans / smpl_scaling
    # an .npz with joints uses them
    np.savez(tmp_path / "j.npz", joints=truth["gt"][0], poses=np.zeros((240, 24, 3)), trans=np.zeros((240, 3)), fps=60)
    np.testing.assert_allclose(M.load_dance(tmp_path / "j.npz"), truth["gt"][0])


def test_load_dance_refuses_bad_files(tmp_path):
    class Evil:
        def __reduce__(self): return (os.system, ("echo pwned > " + str(tmp_path / "pwned"),))
    with open(tmp_path / "evil.pkl", "wb") as f: pickle.dump({"smpl_poses": Evil()}, f)
    with pytest.raises(ValueError, match="evil.pkl"):
        M.load_dance(tmp_path / "evil.pkl")
    assert not (tmp_path / "pwned").exists()
    with open(tmp_path / "nodict.pkl", "wb") as f: pickle.dump([1, 2], f)
    with pytest.raises(ValueError, match="AIST\\+\\+ motion dict"):
        M.load_dance(tmp_path / "nodict.pkl")
    np.savez(tmp_path / "fps30.npz", joints=np.zeros((100, 24, 3)), fps=30.0)
    with pytest.raises(ValueError, match="30 fps"):
        M.load_dance(tmp_path / "fps30.npz")
    np.savez(tmp_path / "keys.npz", foo=np.zeros(3))
    with pytest.raises(ValueError, match="expected 'joints'"):
        M.load_dance(tmp_path / "keys.npz")
    np.save(tmp_path / "obj.npy", np.array([{"a": 1}], dtype=object), allow_pickle=True)
    with pytest.raises(ValueError, match="obj.npy"):
        M.load_dance(tmp_path / "obj.npy")
    np.save(tmp_path / "shape.npy", np.zeros((100, 25, 3)))
    with pytest.raises(ValueError, match="shape.npy: joint positions of shape"):
        M.load_dance(tmp_path / "shape.npy")
    with open(tmp_path / "badscale.pkl", "wb") as f:
        pickle.dump({"smpl_poses": np.zeros((10, 72)), "smpl_trans": np.zeros((10, 3)), "smpl_scaling": np.array([0.0])}, f)
    with pytest.raises(ValueError, match="smpl_scaling"):
        M.load_dance(tmp_path / "badscale.pkl")
    with pytest.raises(FileNotFoundError):
        M.load_dance(tmp_path / "missing.npz")
    (tmp_path / "x.txt").write_text("hi")
    with pytest.raises(ValueError, match="unknown dance format"):
        M.load_dance(tmp_path / "x.txt")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="no dance files"):
        M.list_dances(tmp_path / "empty")
    with pytest.raises(FileNotFoundError):
        M.list_dances(tmp_path / "nowhere")


def test_evaluate_dirs_end_to_end(tmp_path, capsys):
    truth = write_dirs(tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = M.evaluate_dirs(tmp_path / "pred", tmp_path / "gt", tmp_path / "music", out=tmp_path / "out",
                              n_frames=240, chunk=20, progress=False)
    printed = capsys.readouterr().out
    assert "paper (AIST++): GT" in printed and "paper (AIST++): EDGE" in printed and "ours: generated (pred)" in printed
    # the same numbers as evaluate() on the loaded joints, with music matched by AIST++ music id
    loaded = [[M.load_dance(f) for f in M.list_dances(tmp_path / d)] for d in ("pred", "gt")]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        direct = M.evaluate(*loaded, [beats(240, step=20 + 5 * s) for s in range(4)], n_frames=240, chunk=20)
    for k in M.TABLE_KEYS:
        assert res["generated"][k] == pytest.approx(direct[k], rel=1e-4), k
    assert res["ground_truth"]["FID_k"] is None and res["ground_truth"]["BeatAlign"] is not None
    saved = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert saved["generated"]["FID_k"] == pytest.approx(res["generated"]["FID_k"])
    assert saved["settings"]["n_frames"] == 240 and saved["settings"]["freeze"]["pose_mm"] == M.FREEZE_POSE_MM
    rows = list(csv.DictReader((tmp_path / "out" / "metrics.csv").open()))
    assert rows[0]["row"].startswith("ours: generated") and rows[1]["row"].startswith("ours: ground truth")
    paper = [r for r in rows if r["source"].startswith("paper (AIST++)")]
    assert len(paper) == len(M.PAPER_TABLE1) + 1 and all(r["row"].startswith("paper (AIST++)") for r in paper)
    ours_paper = next(r for r in paper if "LongDanceDiff" in r["row"])
    assert float(ours_paper["FID_k"]) == 27.35 and float(ours_paper["Freezing"]) == pytest.approx(0.242)
    assert not list((tmp_path / "out").glob("*.tmp"))             # atomic writes leave nothing behind
    # a .json path writes the .csv beside it
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        M.evaluate_dirs(tmp_path / "pred", tmp_path / "gt", out=tmp_path / "o2" / "m.json", n_frames=240, verbose=False)
    assert (tmp_path / "o2" / "m.json").exists() and (tmp_path / "o2" / "m.csv").exists()


def test_evaluate_dirs_errors(tmp_path):
    write_dirs(tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(ValueError, match="shorter than the evaluation length of 1200"):
            M.evaluate_dirs(tmp_path / "pred", tmp_path / "gt", verbose=False)
        assert M.evaluate_dirs(tmp_path / "pred", tmp_path / "gt", allow_short=True, verbose=False)["settings"]["n_frames"] == 240
        (tmp_path / "music" / "mBR3.npy").unlink()
        with pytest.raises(ValueError, match="no music for 1 generated dance"):
            M.evaluate_dirs(tmp_path / "pred", tmp_path / "gt", tmp_path / "music", n_frames=240, verbose=False)
        with pytest.raises(FileNotFoundError):
            M.evaluate_dirs(tmp_path / "pred", tmp_path / "gt", tmp_path / "nomusic", n_frames=240, verbose=False)
        np.save(tmp_path / "pred" / "broken.npy", np.full((240, 72), np.nan))
        with pytest.raises(ValueError, match="broken.npy: 17280 non-finite"):
            M.evaluate_dirs(tmp_path / "pred", tmp_path / "gt", n_frames=240, verbose=False)


def test_evaluate_dirs_reads_an_aist_layout_dataset(tmp_path):
    write_dirs(tmp_path / "src")
    ds = tmp_path / "dataset"; (ds / "motions").mkdir(parents=True); (ds / "splits").mkdir()
    names = sorted(p.stem for p in (tmp_path / "src" / "gt").glob("*.pkl"))
    for p in (tmp_path / "src" / "gt").glob("*.pkl"): (ds / "motions" / p.name).write_bytes(p.read_bytes())
    (ds / "splits" / "crossmodal_test.txt").write_text("\n".join(names[:3]) + "\n")
    (ds / "ignore_list.txt").write_text(names[0] + "\n")
    assert [f.stem for f in M.list_dances(ds)] == names[1:3]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = M.evaluate_dirs(tmp_path / "src" / "pred", ds, n_frames=240, verbose=False)
    assert res["generated"]["n_gt"] == 2 and res["gt_files"] == [n + ".pkl" for n in names[1:3]]


def test_cli_helpers(tmp_path, capsys):
    write_dirs(tmp_path)
    p = M.add_evaluate_args(argparse.ArgumentParser())
    args = p.parse_args(["--pred", str(tmp_path / "pred"), "--gt", str(tmp_path / "gt"), "--music", str(tmp_path / "music"),
                         "--out", str(tmp_path / "res"), "--n-frames", "240", "--kinetic", "corrected", "--quiet",
                         "--freeze-pose-mm", "0.5", "--norm-eps", "0.01"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = M.evaluate_from_args(args)
    assert res["settings"]["kinetic_accel"] == "corrected" and res["settings"]["freeze"]["pose_mm"] == 0.5
    assert res["settings"]["norm_eps"] == 0.01
    assert (tmp_path / "res" / "metrics.csv").exists()
    assert "paper (AIST++)" in capsys.readouterr().out


def test_audio_music_through_the_music_module(tmp_path):
    music = pytest.importorskip("longdancediff.music")
    if not hasattr(music, "music_features") or not hasattr(music, "synth_music"):
        pytest.skip("music module without music_features/synth_music")
    write_dirs(tmp_path, n=2, T=240, music=None)
    audio, sr, _ = music.synth_music(120, 4.5, seed=0)
    for s in range(2): music.write_wav(tmp_path / "music" / f"mBR{s}.wav", audio, sr)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = M.evaluate_dirs(tmp_path / "pred", tmp_path / "gt", tmp_path / "music", n_frames=240, verbose=False)
    assert 0.0 <= res["generated"]["BeatAlign"] <= 1.0
