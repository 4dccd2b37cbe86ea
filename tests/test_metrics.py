"""Metrics (`metrics`) and evaluation (`evaluate`): vectorized versions against the loop oracles, calibration of the freezing rate, failure
cases, and `evaluate_dirs` end to end on temporary directories in every supported format."""
import argparse, csv, json, os, pickle, sys, warnings
from pathlib import Path

import numpy as np
import pytest
import torch

from longdancediff import metrics as M
from longdancediff import evaluate as E
from longdancediff.skeleton import forward_kinematics, rest_joints

sys.path.insert(0, str(Path(__file__).resolve().parent))
import metric_oracles as O   # the plain-loop definitions the vectorized metrics are checked against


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
    np.testing.assert_allclose(M.kinetic_features(j, accel=accel), O.kinetic_features_loop(j, accel=accel), rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("T", [3, 4, 5, 6, 11])
def test_kinetic_features_match_loop_on_tiny_sequences(T):
    # the windows are clipped at both ends: for very short dances every frame is an edge case
    j = random_walk(T, T)
    for accel in ("reference", "corrected"):
        np.testing.assert_allclose(M.kinetic_features(j, accel=accel), O.kinetic_features_loop(j, accel=accel), rtol=1e-6, atol=1e-9)



@pytest.mark.parametrize("window", [0, 1, 3, 7])
@pytest.mark.parametrize("T", [3, 4, 9, 30])
def test_kinetic_windows_match_loop(window, T):
    # the telescoped sums and the edge padding for other windows, longer than the dance included (T = 3, window 0
    # leaves the last frame's acceleration window empty: NaN on both sides, as in the reference)
    j = random_walk(T, 100 + T)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for accel in ("reference", "corrected"):
            np.testing.assert_allclose(M.kinetic_features(j, window=window, accel=accel),
                                       O.kinetic_features_loop(j, window=window, accel=accel), rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("chunk", [1, 2, 3])
def test_features_do_not_depend_on_the_block_size(monkeypatch, chunk):
    js = np.stack([M.prepare_dance(random_walk(90, s), None) for s in range(5)])
    k, g, gf = M.kinetic_features(js), M.geometric_features(js), M.geometric_features(js, per_frame=True)
    monkeypatch.setattr(M, "KINETIC_CHUNK", chunk); monkeypatch.setattr(M, "GEOMETRIC_CHUNK", chunk)
    np.testing.assert_array_equal(M.kinetic_features(js), k)
    np.testing.assert_array_equal(M.geometric_features(js), g)
    np.testing.assert_array_equal(M.geometric_features(js, per_frame=True), gf)
    np.testing.assert_array_equal(M.geometric_features(js.reshape(5, 1, 90, 24, 3))[:, 0], g)   # any batch shape

@pytest.mark.parametrize("name", list(motions()))
def test_geometric_features_match_loop(name):
    j = M.prepare_dance(motions()[name], None)
    np.testing.assert_array_equal(M.geometric_features(j), O.geometric_features_loop(j))


@pytest.mark.parametrize("name", list(motions()))
def test_other_metrics_match_loops(name):
    j = M.prepare_dance(motions()[name], None)
    music = beats(len(j), offset=4)
    for avg in ("music", "motion"):
        np.testing.assert_allclose(M.beat_align(j, music, avg), O.beat_align_loop(j, music, avg), rtol=1e-9)
    assert M.freezing_rate(j) == O.freezing_rate_loop(j)
    np.testing.assert_allclose(M.pfc(j), O.pfc_loop(j), rtol=1e-6)
    try: fs = M.foot_sliding(j)
    except ValueError:                                              # no foot contact: the oracle refuses too
        with pytest.raises(ValueError, match="no foot joint touches the floor"): O.foot_sliding_loop(j)
    else: np.testing.assert_allclose(fs, O.foot_sliding_loop(j), rtol=1e-6)
    for chunk, off in ((20, None), (20, 120), (7, 3)):
        np.testing.assert_allclose(M.boundary_jerk(j, chunk, off), O.boundary_jerk_loop(j, chunk, off), rtol=1e-6)


def test_diversity_matches_loop():
    rng = np.random.default_rng(0)
    x, ref = rng.normal(size=(12, 72)), rng.normal(size=(30, 72)) * 3 + 1
    np.testing.assert_allclose(M.diversity(x, ref), O.diversity_loop(x, ref), rtol=1e-9)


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
        r = E.evaluate(pred, gt, [beats(240)] * 4, n_frames=240, chunk=20)
        r2 = E.evaluate(np.stack(pred), np.stack(gt).reshape(4, 240, 72), n_frames=240, seconds=99)
    assert set(E.TABLE_KEYS) <= set(r)
    assert r["n_frames"] == 240 and r["n_pred"] == 4 and r["BeatAlign"] > 0.8 and r["Freezing"] == 0.0
    assert r2["BeatAlign"] is None and r2["BoundaryJerk"] is None
    assert r2["FID_k"] == pytest.approx(r["FID_k"]) and r2["Dist_g"] == pytest.approx(r["Dist_g"])
    # seconds * fps sets the length when n_frames is not given
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert E.evaluate(pred, gt, seconds=2.0)["n_frames"] == 120
        assert E.evaluate(pred, gt, seconds=2.0, fps=30.0)["n_frames"] == 60
    # the evaluation translates frame 0's root to the origin: moving a whole dance changes nothing
    moved = [p + np.array([5.0, 1.0, -3.0]) for p in pred]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r3 = E.evaluate(moved, gt, [beats(240)] * 4, n_frames=240, chunk=20)
    for k in E.TABLE_KEYS:
        assert r3[k] == pytest.approx(r[k], rel=1e-4), k


@pytest.mark.filterwarnings("ignore:feature dimensions")
def test_evaluate_failures():
    pred, gt = small_sets()
    with pytest.raises(ValueError, match="at least 2 dances"):
        E.evaluate(pred[:1], gt, n_frames=240)
    with pytest.raises(ValueError, match="at least 2 dances"):
        E.evaluate(pred, gt[:1], n_frames=240)
    bad = [p.copy() for p in pred]; bad[2][17, 5, 1] = np.nan
    with pytest.raises(ValueError, match="generated dance 2: 1 non-finite.*frame 17"):
        E.evaluate(bad, gt, n_frames=240)
    with pytest.raises(ValueError, match=r"shape \(240, 23, 3\)"):
        E.evaluate([p[:, :23] for p in pred], gt, n_frames=240)
    with pytest.raises(ValueError, match="shorter than the evaluation length of 1200"):
        E.evaluate(pred, gt)
    short = pred[:3] + [pred[3][:200]]
    with pytest.raises(ValueError, match=r"generated dance 3 \(200 frames\)"):
        E.evaluate(short, gt, n_frames=240)
    with pytest.warns(UserWarning, match="evaluating every dance at 200 frames"):
        assert E.evaluate(short, gt, n_frames=240, allow_short=True)["n_frames"] == 200
    with pytest.raises(ValueError, match="3 music inputs for 4"):
        E.evaluate(pred, gt, [beats(240)] * 3, n_frames=240)
    with pytest.raises(ValueError, match="freezing rate needs at least 60"):
        E.evaluate([p[:50] for p in pred], gt, n_frames=50)
    with pytest.raises(ValueError, match="accel"):
        E.evaluate(pred, gt, n_frames=240, accel="fixed")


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
    pred_files, gt_files = E.list_dances(tmp_path / "pred"), E.list_dances(tmp_path / "gt")
    assert [f.suffix for f in pred_files] == [".npz", ".npy", ".npz", ".npy"]
    for f, j in zip(pred_files, truth["pred"]):
        np.testing.assert_allclose(E.load_dance(f), j, atol=1e-5)   # .npz via FK of poses + trans, .npy as (T, 72)
    for f, j in zip(gt_files, truth["gt"]):
        np.testing.assert_allclose(E.load_dance(f), j, atol=1e-6)   # translation = smpl_trans / smpl_scaling
    # an .npz with joints uses them
    np.savez(tmp_path / "j.npz", joints=truth["gt"][0], poses=np.zeros((240, 24, 3)), trans=np.zeros((240, 3)), fps=60)
    np.testing.assert_allclose(E.load_dance(tmp_path / "j.npz"), truth["gt"][0])


def test_load_dance_refuses_bad_files(tmp_path):
    class Evil:
        def __reduce__(self): return (os.system, ("echo pwned > " + str(tmp_path / "pwned"),))
    with open(tmp_path / "evil.pkl", "wb") as f: pickle.dump({"smpl_poses": Evil()}, f)
    with pytest.raises(ValueError, match="evil.pkl"):
        E.load_dance(tmp_path / "evil.pkl")
    assert not (tmp_path / "pwned").exists()
    with open(tmp_path / "nodict.pkl", "wb") as f: pickle.dump([1, 2], f)
    with pytest.raises(ValueError, match="nodict.pkl: unknown motion layout: expected a dict"):
        E.load_dance(tmp_path / "nodict.pkl")
    np.savez(tmp_path / "fps30.npz", joints=np.zeros((100, 24, 3)), fps=30.0)
    with pytest.raises(ValueError, match="fps30.npz: dance at 30 fps, expected 60 fps"):
        E.load_dance(tmp_path / "fps30.npz")
    np.savez(tmp_path / "keys.npz", foo=np.zeros(3))
    with pytest.raises(ValueError, match="expected 'joints'"):
        E.load_dance(tmp_path / "keys.npz")
    np.save(tmp_path / "obj.npy", np.array([{"a": 1}], dtype=object), allow_pickle=True)
    with pytest.raises(ValueError, match="obj.npy"):
        E.load_dance(tmp_path / "obj.npy")
    np.save(tmp_path / "shape.npy", np.zeros((100, 25, 3)))
    with pytest.raises(ValueError, match=r"shape.npy: joints: expected shape \(T, 24, 3\)"):
        E.load_dance(tmp_path / "shape.npy")
    with open(tmp_path / "badscale.pkl", "wb") as f:
        pickle.dump({"smpl_poses": np.zeros((10, 72)), "smpl_trans": np.zeros((10, 3)), "smpl_scaling": np.array([0.0])}, f)
    with pytest.raises(ValueError, match="smpl_scaling"):
        E.load_dance(tmp_path / "badscale.pkl")
    with pytest.raises(FileNotFoundError):
        E.load_dance(tmp_path / "missing.npz")
    (tmp_path / "x.txt").write_text("hi")
    with pytest.raises(ValueError, match="unknown dance format"):
        E.load_dance(tmp_path / "x.txt")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="no dance files"):
        E.list_dances(tmp_path / "empty")
    with pytest.raises(FileNotFoundError):
        E.list_dances(tmp_path / "nowhere")


def test_evaluate_dirs_end_to_end(tmp_path, capsys):
    truth = write_dirs(tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = E.evaluate_dirs(tmp_path / "pred", tmp_path / "gt", tmp_path / "music", out=tmp_path / "out",
                              n_frames=240, chunk=20, progress=False)
    printed = capsys.readouterr().out
    assert "paper (AIST++): GT" in printed and "paper (AIST++): EDGE" in printed and "ours: generated (pred)" in printed
    # the same numbers as evaluate() on the loaded joints, with music matched by AIST++ music id
    loaded = [[E.load_dance(f) for f in E.list_dances(tmp_path / d)] for d in ("pred", "gt")]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        direct = E.evaluate(*loaded, [beats(240, step=20 + 5 * s) for s in range(4)], n_frames=240, chunk=20)
    for k in E.TABLE_KEYS:
        assert res["generated"][k] == pytest.approx(direct[k], rel=1e-4), k
    assert res["ground_truth"]["FID_k"] is None and res["ground_truth"]["BeatAlign"] is not None
    saved = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert saved["generated"]["FID_k"] == pytest.approx(res["generated"]["FID_k"])
    assert saved["settings"]["n_frames"] == 240 and saved["settings"]["freeze"]["pose_mm"] == M.FREEZE_POSE_MM
    rows = list(csv.DictReader((tmp_path / "out" / "metrics.csv").open()))
    assert rows[0]["row"].startswith("ours: generated") and rows[1]["row"].startswith("ours: ground truth")
    paper = [r for r in rows if r["source"].startswith("paper (AIST++)")]
    assert len(paper) == len(E.PAPER_TABLE1) + 1 and all(r["row"].startswith("paper (AIST++)") for r in paper)
    ours_paper = next(r for r in paper if "LongDanceDiff" in r["row"])
    assert float(ours_paper["FID_k"]) == 27.35 and float(ours_paper["Freezing"]) == pytest.approx(0.242)
    assert not list((tmp_path / "out").glob("*.tmp"))             # atomic writes leave nothing behind
    # a .json path writes the .csv beside it
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        E.evaluate_dirs(tmp_path / "pred", tmp_path / "gt", out=tmp_path / "o2" / "m.json", n_frames=240, verbose=False)
    assert (tmp_path / "o2" / "m.json").exists() and (tmp_path / "o2" / "m.csv").exists()


def test_evaluate_dirs_errors(tmp_path):
    write_dirs(tmp_path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(ValueError, match="shorter than the evaluation length of 1200"):
            E.evaluate_dirs(tmp_path / "pred", tmp_path / "gt", verbose=False)
        assert E.evaluate_dirs(tmp_path / "pred", tmp_path / "gt", allow_short=True, verbose=False)["settings"]["n_frames"] == 240
        (tmp_path / "music" / "mBR3.npy").unlink()
        with pytest.raises(ValueError, match="no music for 1 generated dance"):
            E.evaluate_dirs(tmp_path / "pred", tmp_path / "gt", tmp_path / "music", n_frames=240, verbose=False)
        with pytest.raises(FileNotFoundError):
            E.evaluate_dirs(tmp_path / "pred", tmp_path / "gt", tmp_path / "nomusic", n_frames=240, verbose=False)
        np.save(tmp_path / "pred" / "broken.npy", np.full((240, 72), np.nan))
        with pytest.raises(ValueError, match=r"broken.npy: joints: contains NaN or inf \(17280 of"):
            E.evaluate_dirs(tmp_path / "pred", tmp_path / "gt", n_frames=240, verbose=False)


def test_evaluate_dirs_reads_an_aist_layout_dataset(tmp_path):
    write_dirs(tmp_path / "src")
    ds = tmp_path / "dataset"; (ds / "motions").mkdir(parents=True); (ds / "splits").mkdir()
    names = sorted(p.stem for p in (tmp_path / "src" / "gt").glob("*.pkl"))
    for p in (tmp_path / "src" / "gt").glob("*.pkl"): (ds / "motions" / p.name).write_bytes(p.read_bytes())
    (ds / "splits" / "crossmodal_test.txt").write_text("\n".join(names[:3]) + "\n")
    (ds / "ignore_list.txt").write_text(names[0] + "\n")
    assert [f.stem for f in E.list_dances(ds, "test")] == names[1:3]
    with pytest.raises(ValueError, match="no split file splits/crossmodal_val.txt for split 'val'; this dataset has test"):
        E.list_dances(ds)                           # the default asks for val + test
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = E.evaluate_dirs(tmp_path / "src" / "pred", ds, n_frames=240, verbose=False, split="test")
    assert res["generated"]["n_gt"] == 2 and res["gt_files"] == [n + ".pkl" for n in names[1:3]]


def test_cli_helpers(tmp_path, capsys):
    write_dirs(tmp_path)
    p = E.add_evaluate_args(argparse.ArgumentParser())
    args = p.parse_args(["--pred", str(tmp_path / "pred"), "--gt", str(tmp_path / "gt"), "--music", str(tmp_path / "music"),
                         "--out", str(tmp_path / "res"), "--n-frames", "240", "--kinetic", "corrected", "--quiet",
                         "--freeze-pose-mm", "0.5", "--norm-eps", "0.01"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = E.evaluate_from_args(args)
    assert res["settings"]["kinetic_accel"] == "corrected" and res["settings"]["freeze"]["pose_mm"] == 0.5
    assert res["settings"]["norm_eps"] == 0.01
    assert (tmp_path / "res" / "metrics.csv").exists()
    assert "paper (AIST++)" in capsys.readouterr().out


def test_audio_music_through_the_music_module(tmp_path):
    from longdancediff import music
    from longdancediff.toy_music import synth_music
    write_dirs(tmp_path, n=2, T=240, music=None)
    audio, sr, _ = synth_music(120, 4.5, seed=0)
    for s in range(2): music.write_wav(tmp_path / "music" / f"mBR{s}.wav", audio, sr)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = E.evaluate_dirs(tmp_path / "pred", tmp_path / "gt", tmp_path / "music", n_frames=240, verbose=False)
    assert 0.0 <= res["generated"]["BeatAlign"] <= 1.0


# ---------------------------------------------------------------- hostile input: options
J = random_walk(240, 11)
FEATS = np.random.default_rng(0).normal(size=(6, 5))

BAD_OPTIONS = [
    ("fps", lambda v: M.kinetic_features(J, fps=v), [np.nan, np.inf, 0.0, -60.0, 1e9]),
    ("window", lambda v: M.kinetic_features(J, window=v), [-1, 1.5, np.nan, 10**6]),
    ("norm_eps", lambda v: M.fid(FEATS, FEATS + 1, norm_eps=v), [np.nan, np.inf, 0.0, -1e-10]),
    ("norm_eps", lambda v: M.diversity(FEATS, FEATS, norm_eps=v), [np.nan, 0.0]),
    ("eps", lambda v: M.frechet_distance(FEATS, FEATS, eps=v), [np.nan, np.inf, 0.0]),
    ("sigma", lambda v: M.beat_align(J, beats(240), sigma=v), [np.nan, np.inf, 0.0, -3.0]),
    ("sigma", lambda v: M.motion_beats(J, sigma=v), [np.nan, np.inf, -1.0, 1e9]),
    ("beat_column", lambda v: M.beat_align(J, beats(240), beat_column=v), [-1, 2.5, np.nan]),
    ("pose_mm", lambda v: M.freezing_rate(J, pose_mm=v), [np.nan, np.inf, -0.1]),
    ("trans_mm", lambda v: M.freezing_rate(J, trans_mm=v), [np.nan, -1.0]),
    ("smooth", lambda v: M.freezing_rate(J, smooth=v), [np.nan, np.inf, -1.0, 1e9]),
    ("window", lambda v: M.freezing_rate(J, window=v), [1, 0, 2.5, np.nan]),
    ("fps", lambda v: M.pfc(J, fps=v), [np.nan, 0.0]),
    ("height_tol", lambda v: M.foot_sliding(J, height_tol=v), [np.nan, -0.1, 1e9]),
    ("floor", lambda v: M.foot_sliding(J, floor=v), [np.nan, np.inf]),
    ("chunk", lambda v: M.boundary_jerk(J, v), [0, -20, 2.5, np.nan]),
    ("offset", lambda v: M.boundary_jerk(J, 20, v), [-1, 0.5]),
    ("fps", lambda v: M.boundary_jerk(J, 20, fps=v), [np.inf, 0.0]),
]


@pytest.mark.parametrize("name,call,values", BAD_OPTIONS, ids=[f"{n}-{i}" for i, (n, _, _) in enumerate(BAD_OPTIONS)])
def test_bad_numeric_options_are_refused_by_name(name, call, values):
    for v in values:
        with pytest.raises(ValueError, match=f"^{name} must be"):
            call(v)


@pytest.mark.parametrize("option,value", [("seconds", np.nan), ("seconds", np.inf), ("seconds", 0.0), ("seconds", -5.0),
                                          ("fps", np.nan), ("fps", 0), ("norm_eps", 0.0), ("norm_eps", np.inf),
                                          ("freeze_smooth", 1e12), ("freeze_pose_mm", np.nan), ("freeze_trans_mm", -1),
                                          ("chunk", 0), ("chunk_offset", -3), ("n_frames", 0), ("n_frames", 1.5)])
def test_evaluate_checks_options_before_any_work(option, value, tmp_path):
    # the dances are not even valid: the option is refused first, and nothing is read from disk
    with pytest.raises(ValueError, match=f"^{option} must be"):
        E.evaluate(None, None, **{option: value})
    with pytest.raises(ValueError, match=f"^{option} must be"):
        E.evaluate_dirs(tmp_path / "missing", tmp_path / "missing", verbose=False, **{option: value})


def test_evaluate_refuses_bad_choices_and_names():
    d = [M.procedural_dance("dance", 120, seed=s) for s in range(2)]
    with pytest.raises(ValueError, match="ba_average='fact'"):
        E.evaluate(d, d, ba_average="fact")
    with pytest.raises(ValueError, match="pred_names: 1 names for 2 dances"):
        E.evaluate(d, d, n_frames=120, pred_names=["a"])
    with pytest.raises(TypeError, match="generated dances: expected a list of dances"):
        E.evaluate(5, d, n_frames=120)


@pytest.mark.parametrize("argv", [["--seconds", "nan"], ["--seconds", "inf"], ["--seconds", "0"], ["--fps", "-60"],
                                  ["--fps", "1e9"], ["--norm-eps", "0"], ["--chunk", "0"], ["--chunk", "2.5"],
                                  ["--n-frames", "-1"], ["--freeze-smooth", "1e9"], ["--freeze-pose-mm", "nan"]])
def test_evaluate_args_refuse_bad_numbers_with_exit_2(argv, capsys):
    p = E.add_evaluate_args(argparse.ArgumentParser(prog="evaluate"))
    with pytest.raises(SystemExit) as e:
        p.parse_args(["--pred", "p", "--gt", "g", *argv])
    assert e.value.code == 2
    assert argv[0] in capsys.readouterr().err


def test_evaluate_args_overwrite_flag():
    p = E.add_evaluate_args(argparse.ArgumentParser())
    assert p.parse_args(["--pred", "p", "--gt", "g"]).overwrite is False
    assert p.parse_args(["--pred", "p", "--gt", "g", "--overwrite"]).overwrite is True
    q = argparse.ArgumentParser(); q.add_argument("--overwrite", action="store_true")
    E.add_evaluate_args(q)                                       # a parser that already has --overwrite keeps its own


# ---------------------------------------------------------------- hostile input: arrays of any kind
def test_metrics_accept_numpy_and_torch_of_any_float_dtype():
    j = M.prepare_dance(M.procedural_dance("dance", 240, seed=4), None)
    ref_k, ref_g = M.kinetic_features(j), M.geometric_features(j)
    ref_b = M.beat_align(j, beats(240))
    for x in (j.astype(np.float16), j.astype(np.float32), torch.from_numpy(j), torch.from_numpy(j).float(),
              torch.from_numpy(j).half(), torch.from_numpy(j).bfloat16()):
        tol = 0.05 if x.dtype in (np.float16, torch.float16, torch.bfloat16) else 1e-5
        np.testing.assert_allclose(M.kinetic_features(x), ref_k, rtol=tol, atol=tol * ref_k.max())
        assert M.geometric_features(x).shape == ref_g.shape
        assert np.isfinite(M.beat_align(x, beats(240))) and np.isfinite(M.freezing_rate(x)) and np.isfinite(M.pfc(x))
        assert M.as_joints(x).dtype == np.float64
    assert M.beat_align(torch.from_numpy(j), torch.from_numpy(beats(240))) == ref_b
    f = torch.from_numpy(FEATS)
    assert M.fid(f.half(), f.bfloat16()) == pytest.approx(M.fid(FEATS, FEATS), abs=0.1)
    assert M.diversity(f.float(), f) == pytest.approx(M.diversity(FEATS, FEATS), rel=1e-5)


@pytest.mark.parametrize("bad,err,match", [
    (np.array([["a"] * 3] * 24), TypeError, "dtype <U1"),
    (np.zeros((10, 24, 3), dtype=object), TypeError, "dtype object"),
    (torch.zeros(10, 24, 3, dtype=torch.complex64), TypeError, "complex64"),
    ("dance.npz", TypeError, "dtype <U9"),
    ([[1, 2], [3]], TypeError, "not a rectangular array"),
    (np.zeros((10, 23, 3)), ValueError, r"shape \(10, 23, 3\)"),
    (np.full((10, 24, 3), 1e7), ValueError, r"within \+-1e\+06 m"),
])
def test_as_joints_refuses_what_is_not_joint_positions(bad, err, match):
    with pytest.raises(err, match=match):
        M.as_joints(bad, "x")
    with pytest.raises((err, ValueError)):
        M.kinetic_features(bad)


def test_features_refuse_bad_sets():
    with pytest.raises(TypeError, match="generated features: expected features"):
        M.fid(np.array([["a", "b"], ["c", "d"]]), FEATS)
    with pytest.raises(ValueError, match="feature sizes differ"):
        M.diversity(FEATS, FEATS[:, :3])
    with pytest.raises(ValueError, match="features contain NaN"):
        M.fid(np.where(FEATS > 1, np.nan, FEATS), FEATS)
    with pytest.raises(ValueError, match="more than the limit of 4096"):
        M.fid(np.zeros((2, 5000)), np.zeros((2, 5000)))
    with pytest.raises(ValueError, match="within"):
        M.diversity(np.full((3, 2), 1e200))


# ---------------------------------------------------------------- hostile input: degenerate cases give defined values
def test_degenerate_dances_give_defined_values():
    still = np.broadcast_to(rest_joints(), (240, 24, 3)).astype(np.float64)
    assert (M.kinetic_features(still, accel="corrected") == 0).all()
    assert np.isfinite(M.kinetic_features(still)).all()         # the reference's precedence slip sees motion in stillness
    assert np.isfinite(M.geometric_features(still)).all()
    assert M.beat_align(still, beats(240)) == 0.0               # never pauses, never moves: no kinematic beat
    assert M.freezing_rate(still) == 1.0
    assert M.pfc(still) == 0.0 and M.foot_sliding(still) == 0.0
    assert M.boundary_jerk(still, 20) == 1.0 == O.boundary_jerk_loop(still, 20)   # no jerk anywhere: seamless
    spike = np.zeros((240, 24, 3)); spike[20:] = 1.0            # jerk only at the one boundary, exactly none inside
    with pytest.raises(ValueError, match="ratio is unbounded"):
        M.boundary_jerk(spike, 20, 20)
    for f, n in ((M.kinetic_features, 3), (M.geometric_features, 2), (M.pfc, 3), (M.foot_sliding, 2), (M.freezing_rate, 60)):
        with pytest.raises(ValueError, match=f"at least {n}"):
            f(still[:1])


def test_degenerate_feature_sets_give_defined_values():
    a = np.random.default_rng(1).normal(size=(2, 72))
    two = np.stack([a[0], a[0]])                                # two identical dances
    assert M.fid(two, two) == 0.0 and M.diversity(two) == 0.0 and M.diversity(two, two) == 0.0
    assert M.fid(a, a) == 0.0                                   # rounding below zero is reported as 0
    few = np.random.default_rng(2).normal(size=(3, 72)), np.random.default_rng(3).normal(size=(4, 72))
    d = M.fid(*few)                                              # fewer dances than feature dimensions
    assert np.isfinite(d) and d >= 0
    with pytest.raises(ValueError, match="at least 2 dances"):
        M.fid(a[:1], a)


def test_music_edge_cases():
    with pytest.raises(ValueError, match="no music beats"):
        M.beat_align(J, np.zeros((0, 438)))                     # zero-length music
    m = beats(240); m[5, M.BEAT_COLUMN] = np.nan
    with pytest.raises(ValueError, match="beat column 53 holds NaN"):
        M.beat_align(J, m)
    with pytest.raises(ValueError, match="must be >= 0"):
        M.music_beats(np.array([-5, 10]))
    with pytest.raises(TypeError, match="music: expected"):
        M.music_beats(np.array(["x", "y"]))
    assert list(M.music_beats(torch.tensor([3, 1, 3]))) == [1, 3]


# ---------------------------------------------------------------- hostile input: files
def _npy_header(path, shape, descr="<f8", data=b""):
    with open(path, "wb") as fh:
        np.lib.format.write_array_header_1_0(fh, {"descr": descr, "fortran_order": False, "shape": shape})
        fh.write(data)
    return path


def test_load_dance_crafted_arrays(tmp_path):
    with pytest.raises(IsADirectoryError, match="is a directory"):
        E.load_dance(tmp_path)
    (tmp_path / "dir.npz").mkdir()
    with pytest.raises(IsADirectoryError, match="dir.npz: is a directory"):
        E.load_dance(tmp_path / "dir.npz")
    with pytest.raises(ValueError, match="huge.npy: declares shape .* over the limit"):
        E.load_dance(_npy_header(tmp_path / "huge.npy", (10**9, 24, 3)))
    with pytest.raises(ValueError, match="short.npy: truncated"):
        E.load_dance(_npy_header(tmp_path / "short.npy", (100, 24, 3), data=b"\0" * 800))
    np.save(tmp_path / "f16.npy", M.procedural_dance("dance", 100).astype(np.float16))
    assert E.load_dance(tmp_path / "f16.npy").shape == (100, 24, 3)
    with pytest.raises(ValueError, match="fps"):
        E.load_dance(tmp_path / "f16.npy", fps=np.nan)
    np.savez(tmp_path / "nanfps.npz", joints=np.zeros((100, 24, 3)), fps=np.nan)
    with pytest.raises(ValueError, match="nanfps.npz: fps"):
        E.load_dance(tmp_path / "nanfps.npz")
    # our own dance files carry the music path and metadata as text: they load
    np.savez(tmp_path / "ours.npz", joints=np.zeros((100, 24, 3)), fps=60.0, music=np.str_("song.wav"), meta=np.str_("{}"))
    assert E.load_dance(tmp_path / "ours.npz").shape == (100, 24, 3)
    np.savez(tmp_path / "strjoints.npz", joints=np.array(["a", "b"]))
    with pytest.raises(ValueError, match="strjoints.npz: joints"):
        E.load_dance(tmp_path / "strjoints.npz")
    (tmp_path / "fake.npz").write_bytes(b"PK\x03\x04 not really a zip")
    with pytest.raises(ValueError, match="fake.npz"):
        E.load_dance(tmp_path / "fake.npz")


def test_load_dance_crafted_pickles(tmp_path):
    class Evil:
        def __reduce__(self): return (os.system, ("true",))
    with open(tmp_path / "evil.pkl", "wb") as f: pickle.dump({"smpl_poses": Evil()}, f)
    with pytest.raises(ValueError, match="^.*evil.pkl: refused"):
        E.load_dance(tmp_path / "evil.pkl")
    with open(tmp_path / "strs.pkl", "wb") as f:
        pickle.dump({"smpl_poses": "x" * 72, "smpl_trans": np.zeros((1, 3)), "smpl_scaling": np.ones(1)}, f)
    with pytest.raises(ValueError, match="strs.pkl"):
        E.load_dance(tmp_path / "strs.pkl")
    with open(tmp_path / "nan.pkl", "wb") as f:
        pickle.dump({"smpl_poses": np.full((5, 72), np.nan), "smpl_trans": np.zeros((5, 3)), "smpl_scaling": np.ones(1)}, f)
    with pytest.raises(ValueError, match="nan.pkl: smpl_poses has NaN or inf"):
        E.load_dance(tmp_path / "nan.pkl")
    (tmp_path / "trunc.pkl").write_bytes(pickle.dumps({"smpl_poses": np.zeros((5, 72))})[:20])
    with pytest.raises(ValueError, match="trunc.pkl"):
        E.load_dance(tmp_path / "trunc.pkl")


def test_list_dances_and_music_refuse_bad_paths(tmp_path):
    (tmp_path / "file.npy").write_bytes(b"x")
    with pytest.raises(NotADirectoryError, match="file.npy: is a file"):
        E.list_dances(tmp_path / "file.npy")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="no dance files"):
        E.list_dances(tmp_path / "empty")
    with pytest.raises(ValueError, match="unknown split '../../etc/passwd'; choose from train, val, test, all"):
        E.list_dances(tmp_path / "empty", split="../../etc/passwd")
    ds = tmp_path / "aist"; (ds / "motions").mkdir(parents=True); (ds / "splits").mkdir()
    np.save(ds / "motions" / "a.npy", np.zeros((100, 24, 3)))
    (ds / "splits" / "crossmodal_test.txt").write_bytes(b"\xff\xfe\x00binary")
    with pytest.raises(ValueError, match="not a list of sequence names: not UTF-8"):
        E.list_dances(ds, "test")
    with pytest.raises(IsADirectoryError, match="is a directory"):
        E.load_music(tmp_path / "empty")
    np.save(tmp_path / "none.npy", np.zeros((0, 438)))
    with pytest.raises(ValueError, match="none.npy: music features with no frames"):
        E.load_music(tmp_path / "none.npy")
    m = beats(100); m[3, 7] = np.inf; np.save(tmp_path / "inf.npy", m)
    with pytest.raises(ValueError, match="inf.npy: music features contain NaN or inf"):
        E.load_music(tmp_path / "inf.npy")
    with pytest.raises(ValueError, match="over the limit"):
        E.load_music(_npy_header(tmp_path / "big.npy", (10**8, 438)))
    with pytest.raises(NotADirectoryError, match="is a file, not a directory of music"):
        E.find_music(tmp_path / "a.npy", tmp_path / "file.npy")


# ---------------------------------------------------------------- hostile input: results
def _fake_result(**gen):
    g = {k: 1.0 for k in E.TABLE_KEYS}; g.update(n_pred=2, n_gt=2, **gen)
    return dict(pred_dir="pred", gt_dir="gt", music_dir=None, generated=g, ground_truth=dict(g),
                settings=dict(n_frames=120, fps=60.0, kinetic_accel="reference", ba_average="music", chunk=None,
                              chunk_offset=None, norm_eps=1e-10, freeze=dict(window=60, pose_mm=0.3, trans_mm=0.3, smooth=3.0)))


def test_write_results_all_or_nothing_and_finite(tmp_path):
    out = tmp_path / "res"
    for bad in (np.nan, np.inf, -np.inf):
        with pytest.raises(ValueError, match="result.generated.FID_k: the result is .*not a finite number"):
            E.write_results(_fake_result(FID_k=bad), out)
        assert not out.exists() or not list(out.iterdir())
    csv_path, json_path = E.write_results(_fake_result(FootSliding=None), out)
    assert json.loads(json_path.read_text())["generated"]["FootSliding"] is None
    before = json_path.read_text()
    with pytest.raises(FileExistsError, match="metrics.csv: already exists"):
        E.write_results(_fake_result(FID_k=2.0), out, overwrite=False)
    assert json_path.read_text() == before
    E.write_results(_fake_result(FID_k=2.0), out)                 # the default replaces, as before
    assert json.loads(json_path.read_text())["generated"]["FID_k"] == 2.0
    assert sorted(p.name for p in out.iterdir()) == ["metrics.csv", "metrics.json"]   # no temporaries left
    (tmp_path / "plain").write_text("x")
    with pytest.raises(NotADirectoryError, match="plain: is a file"):
        E.write_results(_fake_result(), tmp_path / "plain")
    with pytest.raises(TypeError, match="result: expected the dict"):
        E.write_results([1, 2], out)


def test_evaluate_result_is_finite_and_foot_sliding_none_without_contact(tmp_path):
    d = [M.procedural_dance("dance", 120, seed=s).astype(np.float64) for s in range(3)]
    res = E.evaluate(d, d, n_frames=120, chunk=20)
    for k in ("FID_k", "FID_g", "Dist_k", "Dist_g", "Freezing", "PFC", "FootSliding", "BoundaryJerk"):
        assert np.isfinite(res[k]), k
    assert res["FID_k"] >= 0 and res["FID_g"] >= 0
    write_dirs(tmp_path)
    E.evaluate_dirs(tmp_path / "pred", tmp_path / "gt", out=tmp_path / "out", n_frames=120, verbose=False)
    with pytest.raises(FileExistsError, match="already exists"):
        E.evaluate_dirs(tmp_path / "missing", tmp_path / "gt", out=tmp_path / "out", n_frames=120, verbose=False, overwrite=False)


def test_procedural_dance_options_are_checked():
    for kw, name in ((dict(n_frames=0), "n_frames"), (dict(fps=np.nan), "fps"), (dict(bpm=np.inf), "bpm"), (dict(jitter_mm=-1), "jitter_mm")):
        with pytest.raises(ValueError, match=f"^{name} must be"):
            M.procedural_dance(**kw)


# --- the evaluation protocol: splits and the ground-truth reference, on the toy dataset (AIST++ layout)

@pytest.fixture(scope="module")
def toy_aist(tmp_path_factory):
    from longdancediff.toy import make_toy_dataset
    d = tmp_path_factory.mktemp("toy") / "toy"
    make_toy_dataset(d, n=8, seconds=3, seed=0, progress=False)
    return d


def _names(d, split):
    return set((d / "splits" / f"crossmodal_{split}.txt").read_text().split())


def test_default_split_is_val_plus_test(toy_aist):
    assert E.DEFAULT_SPLITS == ("val", "test")
    ignored = set((toy_aist / "ignore_list.txt").read_text().split())
    want = (_names(toy_aist, "val") | _names(toy_aist, "test")) - ignored
    got = [f.stem for f in E.list_dances(toy_aist)]
    assert set(got) == want and len(got) == len(want) == 4
    assert [f.stem for f in E.list_dances(toy_aist, "test,val")] == got            # order of the names does not matter
    assert [f.stem for f in E.list_dances(toy_aist, ["val", "test"])] == got
    assert len(E.list_dances(toy_aist, "test")) == 2 and len(E.list_dances(toy_aist, "val")) == 2
    every = [f.stem for f in E.list_dances(toy_aist, "all")]
    assert len(every) == len(list((toy_aist / "motions").glob("*.pkl"))) - len(ignored) and not set(every) & ignored


def test_multi_split_counts_in_evaluate_dirs(toy_aist):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        one = E.evaluate_dirs(toy_aist, toy_aist, n_frames=120, verbose=False, split="test")
        two = E.evaluate_dirs(toy_aist, toy_aist, n_frames=120, verbose=False, split=("test", "val"))
    assert (one["generated"]["n_pred"], one["generated"]["n_gt"]) == (2, 2)
    assert (two["generated"]["n_pred"], two["generated"]["n_gt"]) == (4, 4)
    assert two["settings"]["split"] == "test,val" and two["settings"]["gt_protocol"] == "split"


@pytest.mark.parametrize("bad", ["tset", "test,vall", "", "train;test"])
def test_unknown_split_names_the_allowed_ones(toy_aist, bad):
    with pytest.raises(ValueError, match="choose from train, val, test, all"):
        E.list_dances(toy_aist, bad)
    with pytest.raises(ValueError, match="unknown split"):
        E.evaluate_dirs(toy_aist, toy_aist, n_frames=120, verbose=False, split=bad)
    with pytest.raises(TypeError, match="split must be"):
        E.parse_splits(["test", 3])


def test_bailando_protocol_reads_every_sequence_at_full_length(toy_aist):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        split = E.evaluate_dirs(toy_aist, toy_aist, n_frames=120, verbose=False, norm_eps=0.01)
        bail = E.evaluate_dirs(toy_aist, toy_aist, n_frames=120, verbose=False, norm_eps=0.01, gt_protocol="bailando")
        every = [E.load_dance(f) for f in E.list_dances(toy_aist, "all")]
        preds = [E.load_dance(f) for f in E.list_dances(toy_aist)]
        full = E.evaluate(preds, every, n_frames=120, gt_full_length=True, norm_eps=0.01)
        cut = E.evaluate(preds, [g[:120] for g in every], n_frames=120, norm_eps=0.01)
    assert all(len(g) == 180 for g in every)             # 3 s dances, longer than the 120 evaluated frames
    assert bail["generated"]["n_gt"] == len(every) == 8 and split["generated"]["n_gt"] == 4
    assert bail["generated"]["FID_k"] == pytest.approx(full["FID_k"], rel=1e-9)    # the whole 180 frames, not the first 120
    assert abs(full["FID_k"] - cut["FID_k"]) > 1e-3 * abs(cut["FID_k"])
    assert bail["ground_truth"]["FID_k"] > 0 and split["ground_truth"]["FID_k"] is None
    assert bail["generated"]["BeatAlign"] == split["generated"]["BeatAlign"] and bail["settings"]["n_reference"] == 8
    with pytest.raises(ValueError, match="gt_protocol must be one of split, bailando"):
        E.evaluate_dirs(toy_aist, toy_aist, verbose=False, gt_protocol="Bailando")


def test_gt_full_length_allows_short_ground_truth():
    preds = [M.procedural_dance("dance", 120, seed=s) for s in range(3)]
    gts = [M.procedural_dance("dance", 60 + 20 * s, seed=10 + s) for s in range(3)]
    with pytest.raises(ValueError, match="shorter than the evaluation length"):
        E.evaluate(preds, gts, n_frames=120)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = E.evaluate(preds, gts, n_frames=120, gt_full_length=True, norm_eps=0.01)
    assert r["n_gt"] == 3 and r["gt_full_length"] is True and r["n_frames"] == 120


# ---------------------------------------------------------------- motion against its data: known answers
FPS = 60.0


def walk(v, T=301, direction=(1.0, 0.0, 0.0)):
    "Every joint of the rest pose moving at `v` m/s along `direction`: `(T, 24, 3)`."
    return rest_joints().astype(np.float64)[None] + np.arange(T)[:, None, None] / FPS * v * np.asarray(direction)


def chunked(v=1.0, jump=0.05, chunk=20, offset=60, T=301):
    "`walk(v)` whose first frame of every chunk (from `offset`) jumps `jump` m further along x."
    d = walk(v, T)
    for s in range(offset, T, chunk): d[s:] += np.array([jump, 0.0, 0.0])
    return d


def test_speeds_have_the_documented_shapes_and_units():
    d = walk(2.0, T=50)
    assert M.joint_speeds(d).shape == (49, 24) and M.body_speed(d).shape == (49,) and M.frame_peaks(d).shape == (49,)
    np.testing.assert_allclose(M.joint_speeds(d), 2.0, rtol=1e-9)
    np.testing.assert_allclose(M.body_speed(d, fps=30.0), 1.0, rtol=1e-9)       # the same steps at half the frame rate
    np.testing.assert_allclose(M.body_speed(d.reshape(50, 72)), 2.0, rtol=1e-9)  # (T, 72) as well


@pytest.mark.parametrize("make", [lambda x: x, lambda x: torch.from_numpy(x), lambda x: list(x)])
def test_speed_ratio_twice_as_fast_is_2(make):
    ref = np.stack([walk(1.0), walk(1.0, direction=(0.0, 0.0, 1.0))])          # (N, T, 24, 3)
    assert M.speed_ratio(walk(2.0), make(ref)) == pytest.approx(2.0, rel=1e-9)
    assert M.speed_ratio(make(ref), make(ref)) == pytest.approx(1.0, rel=1e-12)
    assert M.speed_ratio([walk(1.0, T=101), walk(4.0, T=201)], walk(1.0)) == pytest.approx((100 + 4 * 200) / 300, rel=1e-9)


def test_speed_ratio_refuses_a_still_reference_and_empty_sets():
    still = walk(0.0)
    with pytest.raises(ValueError, match="never move"): M.speed_ratio(walk(1.0), still)
    with pytest.raises(ValueError, match="generated dances: no dances|dances: no dances"): M.speed_ratio([], walk(1.0))
    with pytest.raises(TypeError, match="expected a dance"): M.speed_ratio("dance.npz", walk(1.0))
    bad = walk(1.0); bad[5, 3, 0] = np.nan
    with pytest.raises(ValueError, match="non-finite"): M.speed_ratio(bad, walk(1.0))


@pytest.mark.parametrize("k", [1, 5, 12])
def test_glitch_rate_of_k_teleports_is_k_over_frames(k):
    ref = [walk(1.0), walk(1.5)]
    thr = M.glitch_threshold(ref)
    assert thr == pytest.approx(1.5, rel=1e-9)
    d = walk(1.0)
    for t in range(30, 30 + 17 * k, 17): d[t:, 22] += np.array([0.0, 0.0, 0.4])   # a hand jumps 40 cm, k times
    assert M.glitch_rate(d, thr) == pytest.approx(k / (len(d) - 1), abs=1e-12)
    assert M.glitch_rate(walk(1.0), thr) == 0.0


def test_glitch_threshold_is_the_percentile_of_frame_peaks():
    rng = np.random.default_rng(0)
    ref = [rng.normal(scale=0.01, size=(400, 24, 3)).cumsum(0) for _ in range(3)]
    peaks = np.concatenate([[max(np.linalg.norm(r[t] - r[t - 1], axis=-1)) * FPS for t in range(1, len(r))] for r in ref])
    assert M.glitch_threshold(ref) == pytest.approx(np.percentile(peaks, 99.9), rel=1e-12)
    assert M.glitch_rate(ref, M.glitch_threshold(ref)) <= 0.002            # the reference's own: about 1 in 1000
    assert M.glitch_rate(ref, M.glitch_threshold(ref, percentile=50)) == pytest.approx(0.5, abs=0.01)
    with pytest.raises(ValueError, match="percentile must be"): M.glitch_threshold(ref, percentile=101)
    with pytest.raises(ValueError, match="threshold must be"): M.glitch_rate(ref, -1.0)


def _seam_ratio_loop(p, chunk, offset):
    "The definition, frame by frame: body speed into each chunk's first frame over that into the other chunk frames."
    at, inside = [], []
    for t in range(max(offset, 1), len(p)):
        s = np.mean([np.linalg.norm(p[t, j] - p[t - 1, j]) for j in range(24)]) * FPS
        (at if (t - offset) % chunk == 0 else inside).append(s)
    return np.mean(at) / np.mean(inside)


@pytest.mark.parametrize("jump", [0.0, 0.02, 0.05])
def test_seam_ratio_known_answer(jump):
    assert M.seam_ratio(chunked(1.0, jump), 20, 60) == pytest.approx(1.0 + jump * FPS, rel=1e-9)


@pytest.mark.parametrize("chunk,offset", [(20, 60), (20, 0), (7, 3), (10, 1)])
def test_seam_ratio_matches_the_loop(chunk, offset):
    p = random_walk(150, 3)
    assert M.seam_ratio(p, chunk, offset) == pytest.approx(_seam_ratio_loop(p, chunk, offset), rel=1e-9)
    at, inside = M.seam_speeds(p, chunk, offset)
    assert len(at) + len(inside) == len(p) - max(offset, 1)


def test_seam_ratio_degenerate_cases():
    assert M.seam_ratio(walk(0.0), 20, 60) == 1.0                        # still: seamless
    step = walk(0.0); step[80:] += 1.0                                   # one jump, still otherwise
    with pytest.raises(ValueError, match="ratio is unbounded"): M.seam_ratio(step, 20, 60)
    with pytest.raises(ValueError, match="need both"): M.seam_ratio(walk(1.0), 20, 400)
    with pytest.raises(ValueError, match="chunk must be"): M.seam_ratio(walk(1.0), 0, 60)


def test_seam_grid_says_why_seams_cannot_be_measured():
    assert M.seam_grid(dict(chunk=20, chunk_offset=60, seam_blend=0, seed=3)) == (20, 60)
    for meta, why in (({}, "no chunk and chunk_offset"), (dict(chunk=20, chunk_offset=60), "does not say whether seam blending"),
                      (dict(chunk=20, chunk_offset=60, seam_blend=20), "seam blending was on \\(seam_blend=20\\)"),
                      (dict(chunk=0, chunk_offset=60, seam_blend=0), "meta chunk must be"),
                      (dict(chunk=20, chunk_offset=60, seam_blend=-1), "meta seam_blend must be"),
                      (dict(chunk=20, chunk_offset="60", seam_blend=0), "meta chunk_offset must be")):
        with pytest.raises(ValueError, match=why): M.seam_grid(meta)
    with pytest.raises(TypeError, match="meta: expected a dict"): M.seam_grid([20, 60])


def test_seam_grid_of_a_generated_dance_matches_the_sampler():
    from longdancediff.cli import bundled_checkpoint
    from longdancediff.sampling import generate, load_dance_model
    dm = load_dance_model(bundled_checkpoint())
    c = dm.config
    music = np.zeros((int(1.5 * c.fps), c.music_dim), np.float32)
    d = generate(dm, music, steps=1, seam_blend=0)
    chunk, offset = M.seam_grid(d.meta)
    assert chunk == c.future_len and 0 <= offset < len(d)
    assert np.isfinite(M.seam_ratio(d.joints, chunk, offset))
    with pytest.raises(ValueError, match="seam blending was on"): M.seam_grid(generate(dm, music, steps=1, seam_blend=5).meta)


def test_foot_sliding_ratio_and_fid_k():
    ref = [walk(0.5), walk(0.6), walk(0.7)]
    assert M.mean_foot_sliding(ref) == pytest.approx(0.6 / FPS * 1000, rel=1e-9)    # mm per frame
    rising = walk(1.0, direction=(0.0, 30.0, 0.0))                     # 50 cm a frame upwards: on the floor in frame 0 only
    assert M.mean_foot_sliding([rising]) is None
    assert M.mean_foot_sliding([rising, walk(0.6)]) == pytest.approx(10.0, rel=1e-9)   # the dances that touch the floor
    dances = [M.procedural_dance("dance", 200, seed=s) for s in range(4)]
    want = M.fid(np.stack([M.kinetic_features(M.prepare_dance(d, None)) for d in dances[:2]]),
                 np.stack([M.kinetic_features(M.prepare_dance(d, None)) for d in dances[2:]]))
    assert M.fid_k(dances[:2], dances[2:]) == pytest.approx(want, rel=1e-12)


def test_motion_against_data_dict():
    ref = [walk(0.9), walk(1.0), walk(1.1)]
    meta = dict(chunk=20, chunk_offset=60, seam_blend=0)
    r = M.motion_against_data([chunked(2.0, 0.05), walk(2.0)], ref, [meta, meta])
    assert r["speed_ratio"] == pytest.approx(M.speed_ratio([chunked(2.0, 0.05), walk(2.0)], ref), rel=1e-12)
    assert r["ref_speed"] == pytest.approx(1.0, rel=1e-9)
    assert r["seam_ratio"] == pytest.approx((2.0 + 3.0 + 2.0) / 2 / 2.0, rel=1e-9)   # pooled over the two dances
    assert r["glitch_rate"] == 1.0 and r["ref_glitch_rate"] <= 0.002 and r["glitch_percentile"] == 99.9
    assert r["foot_sliding_ratio"] == pytest.approx(r["foot_sliding"] / r["ref_foot_sliding"], rel=1e-12)
    assert r["FID_k"] == pytest.approx(M.fid_k([chunked(2.0, 0.05), walk(2.0)], ref), rel=1e-12)
    assert (r["n_pred"], r["n_ref"], r["seam_note"]) == (2, 3, "")
    assert M.motion_against_data(walk(2.0), ref, with_fid=False)["FID_k"] is None
    blended = M.motion_against_data([walk(2.0)], ref, [dict(meta, seam_blend=20)])
    assert blended["seam_ratio"] is None and "generated dance 0: seam blending was on" in blended["seam_note"]
    assert M.motion_against_data(walk(2.0), ref)["seam_note"].startswith("no meta")
    with pytest.raises(ValueError, match="1 meta dicts for 2 generated dances"): M.motion_against_data([walk(2.0)] * 2, ref, [meta])
    still = M.motion_against_data(walk(2.0), [walk(0.0)] * 2)                 # a still reference: no ratios, no error
    assert (still["speed_ratio"], still["foot_sliding_ratio"], still["glitch_rate"]) == (None, None, 1.0)
    short = M.motion_against_data(walk(2.0), ref, [dict(meta, chunk_offset=400)])
    assert short["seam_ratio"] is None and "need both" in short["seam_note"]


def _write_meta_dirs(root, seam_blend):
    "Generated .npz dances with a meta (chunks of 20 after 60 frames, each jumping 5 cm) and ground-truth .npy dances."
    from longdancediff.dance import Dance
    (root / "pred").mkdir(); (root / "gt").mkdir()
    for s in range(3):
        Dance(None, None, chunked(1.0 + 0.1 * s, 0.05, T=240).astype(np.float32), 60.0, None,
              dict(chunk=20, chunk_offset=60, seam_blend=seam_blend, seed=s)).save(root / "pred" / f"gen{s}.npz")
        np.save(root / "gt" / f"gt{s}.npy", walk(0.5 + 0.1 * s, T=240).astype(np.float32))


def test_evaluate_reports_the_motion_against_its_data(tmp_path, capsys):
    _write_meta_dirs(tmp_path, 0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = E.evaluate_dirs(tmp_path / "pred", tmp_path / "gt", n_frames=240, verbose=True, progress=False)
    g = res["generated"]
    assert g["SpeedRatio"] == pytest.approx(M.speed_ratio([chunked(1.0 + 0.1 * s, 0.05, T=240) for s in range(3)],
                                                          [walk(0.5 + 0.1 * s, T=240) for s in range(3)]), rel=1e-5)
    assert g["SeamRatio"] == pytest.approx(np.mean([1.0 + 0.1 * s + 3.0 for s in range(3)]) / 1.1, rel=1e-4)
    assert g["motion"]["FID_k"] is None and g["FID_k"] is not None          # FID_k: the table's, computed once
    out = capsys.readouterr().out
    assert "motion against the 3 ground-truth dances" in out and f"speed ratio         {g['SpeedRatio']:.2f}" in out
    assert f"seam ratio          {g['SeamRatio']:.2f}" in out and "glitch rate" in out and "foot-sliding ratio" in out


def test_evaluate_command_says_why_seams_were_not_measured(tmp_path, capsys):
    from longdancediff.cli import main
    _write_meta_dirs(tmp_path, 20)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert main(["evaluate", "--pred", str(tmp_path / "pred"), "--gt", str(tmp_path / "gt"), "--n-frames", "240", "--quiet"]) == 0
    out = capsys.readouterr().out
    assert "seam ratio          not measured: generated dance 0: seam blending was on (seam_blend=20)" in out
    assert "speed ratio" in out
    for f in (tmp_path / "pred").iterdir(): np.save(f.with_suffix(".npy"), np.load(f)["joints"]); f.unlink()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert main(["evaluate", "--pred", str(tmp_path / "pred"), "--gt", str(tmp_path / "gt"), "--n-frames", "240", "--quiet"]) == 0
    assert "seam ratio          not measured: generated dance 0: no chunk and chunk_offset" in capsys.readouterr().out
