"""Plain-loop oracles for `longdancediff.metrics`: each measure's definition written as directly as
possible (loops over joints, frames, window offsets, relations, beats, sub-sequences, stencils).
They are slow (about a second per 20-second dance) and exist only to be compared with the
vectorized versions, by tests/test_metrics.py and benchmarks/perf/bench_metrics.py."""
import math

import numpy as np
from scipy.ndimage import gaussian_filter, gaussian_filter1d

from longdancediff.metrics import (BEAT_COLUMN, EVAL_FPS, FREEZE_POSE_MM, FREEZE_SMOOTH, FREEZE_TRANS_MM, FREEZE_WINDOW,
                                   GEO_TIME_PER_FRAME, GEOMETRIC_FEATURES, MAX_SMOOTH, as_joints, music_beats,
                                   _check_feature_set, _contact_args, _fps, _freeze_thresholds, _kinetic_args, _smooth_sigma)
from longdancediff.files import check_number
from longdancediff.skeleton import CONTACT_HEIGHT_TOL, FOOT_JOINTS, METRIC_JOINT_NAMES, N_JOINTS, rest_joints

__all__ = ["kinetic_features_loop", "geometric_features_loop", "diversity_loop", "beat_align_loop", "freezing_rate_loop",
           "pfc_loop", "foot_sliding_loop", "boundary_jerk_loop"]


def kinetic_features_loop(joints, fps: float = EVAL_FPS, window: int = 2, accel: str = "reference") -> np.ndarray:
    "Oracle for `kinetic_features`: the definition as loops, one dance `(T, 24, 3)` -> `(72,)` float32."
    fps, window = _kinetic_args(fps, window, accel)
    p = as_joints(joints, min_frames=3); T = len(p); dt = 1.0 / fps
    feats = []
    for j in range(N_JOINTS):
        ke_h = ke_v = ee = 0.0
        for i in range(1, T):
            s, n = np.zeros(3), 0
            for k in range(i - window, i + window + 1):
                if k - 1 < 0 or k >= T: continue
                s += p[k, j] - p[k - 1, j]; n += 1
            v = s / (n * dt)
            ke_h += np.linalg.norm(np.array([v[0], v[2]])) ** 2
            ke_v += np.linalg.norm(np.array([v[1]])) ** 2
            s, n = np.zeros(3), 0
            for k in range(i - window, i + window + 1):
                if k - 1 < 0 or k + 1 >= T: continue
                v2 = (p[k + 1, j] - p[k, j]) / dt
                v1 = p[k, j] - p[k - 1, j] / dt if accel == "reference" else (p[k, j] - p[k - 1, j]) / dt
                s += (v2 - v1) / dt; n += 1
            ee += np.linalg.norm(s / n)
        feats += [ke_h / (T - 1), ke_v / (T - 1), ee / (T - 1)]
    return np.array(feats, dtype=np.float32)


def geometric_features_loop(joints) -> np.ndarray:
    "Oracle for `geometric_features`: the definition as loops, one dance `(T, 24, 3)` -> `(32,)` float32."
    p = as_joints(joints, min_frames=2)
    def point(f, name):
        if name == "zero": return np.array([0.0, 0.0, 0.0])
        if name == "y_unit": return np.array([0.0, 1.0, 0.0])
        if name == "minus_y_unit": return np.array([0.0, -1.0, 0.0])
        if name == "y_min": return np.array([0.0, min(y for (_, y, _) in p[f]), 0.0])
        return p[f, METRIC_JOINT_NAMES.index(name)]
    rows = []
    with np.errstate(divide="ignore", invalid="ignore"):
        for f in range(1, len(p)):
            row = []
            for kind, pts, thr in GEOMETRIC_FEATURES:
                q = [point(f, n) for n in pts]
                if kind == "move":
                    a, b, c = q[0], q[1], q[2]; a0, c0 = point(f - 1, pts[0]), point(f - 1, pts[2])
                    v = (c - a) - (c0 - a0)
                    row.append(np.dot(v, b - a) / np.linalg.norm(b - a) / GEO_TIME_PER_FRAME > thr)
                elif kind == "nmove":
                    a, b, c, d = q; a0, d0 = point(f - 1, pts[0]), point(f - 1, pts[3])
                    v = (d - a) - (d0 - a0); n = np.cross(c - a, b - a)
                    row.append(np.dot(v, n) / np.linalg.norm(n) / GEO_TIME_PER_FRAME > thr)
                elif kind == "plane":
                    a, b, c, d = q; n = np.cross(c - a, b - a)
                    row.append(np.dot(n, d - a) / np.linalg.norm(n) > thr)
                elif kind == "nplane":
                    a, b, c, d = q
                    row.append(np.dot(b - a, d - c) / np.linalg.norm(b - a) > thr)
                elif kind == "angle":
                    a, b, c, d = q; u, w = b - a, d - c
                    ang = np.degrees(np.arccos(np.dot(u, w) / (np.linalg.norm(u) * np.linalg.norm(w))))
                    row.append(thr[0] < ang < thr[1])
                elif kind == "fast":
                    row.append(np.linalg.norm(q[0] - point(f - 1, pts[0])) / GEO_TIME_PER_FRAME > thr)
            rows.append(row)
    return np.array(rows, dtype=np.float32).mean(axis=0)


def diversity_loop(feats: np.ndarray, ref: np.ndarray | None = None) -> float:
    "Oracle for `diversity`: the double loop over pairs."
    x = _check_feature_set(feats, "features")
    if ref is not None:
        ref = _check_feature_set(ref, "reference features"); x = (x - ref.mean(0)) / (ref.std(0) + 1e-10)
    n, dist = len(x), 0.0
    for i in range(n):
        for j in range(i + 1, n): dist += np.linalg.norm(x[i] - x[j])
    return dist / ((n * n - n) / 2)


def beat_align_loop(joints, music, average: str = "music", sigma: float = 3.0, beat_column: int = BEAT_COLUMN) -> float:
    "Oracle for `beat_align`: speed per frame, filter, minima and nearest beats in loops."
    if average not in ("music", "motion"): raise ValueError(f"average={average!r}: use 'music' or 'motion'")
    sigma = check_number("sigma", sigma, 0, MAX_SMOOTH * 10, lo_open=True)
    p = as_joints(joints, min_frames=2)
    speed = np.array([np.mean([np.linalg.norm(p[t + 1, j] - p[t, j]) for j in range(N_JOINTS)]) for t in range(len(p) - 1)])
    sm = gaussian_filter(speed, 5.0)
    kb = [t for t in range(1, len(sm) - 1) if sm[t] < sm[t - 1] and sm[t] < sm[t + 1]]
    mb = [int(b) for b in music_beats(music, len(sm), beat_column)]
    if not mb: raise ValueError(f"no music beats within the dance's first {len(sm)} frames")
    if not kb: return 0.0
    src, dst = (mb, kb) if average == "music" else (kb, mb)
    return sum(math.exp(-min((k - b) ** 2 for k in dst) / (2 * sigma ** 2)) for b in src) / len(src)


def freezing_rate_loop(joints, window: int = FREEZE_WINDOW, pose_mm: float = FREEZE_POSE_MM, trans_mm: float = FREEZE_TRANS_MM,
                       smooth: float = FREEZE_SMOOTH) -> float:
    "Oracle for `freezing_rate`: sub-sequences and frames in loops (same temporal smoothing)."
    window, smooth = check_number("window", window, 2, integer=True), _smooth_sigma("smooth", smooth)
    pose_mm, trans_mm = _freeze_thresholds(pose_mm, trans_mm)
    p = as_joints(joints, min_frames=window)
    if smooth > 0: p = gaussian_filter1d(p, smooth, axis=0, mode="nearest")
    frozen = []
    for w in range(len(p) // window):
        dp = dt = 0.0
        for t in range(w * window + 1, (w + 1) * window):
            dp += np.mean([np.linalg.norm((p[t, j] - p[t, 0]) - (p[t - 1, j] - p[t - 1, 0])) for j in range(1, N_JOINTS)])
            dt += np.linalg.norm(p[t, 0] - p[t - 1, 0])
        dp, dt = 1000 * dp / (window - 1), 1000 * dt / (window - 1)
        frozen.append(dp <= pose_mm and dt <= trans_mm)
    return sum(frozen) / len(frozen)


def pfc_loop(joints, fps: float = EVAL_FPS) -> float:
    "Oracle for `pfc`: frame by frame."
    p = as_joints(joints, min_frames=3); dt = 1.0 / _fps(fps)
    acc = []
    for t in range(1, len(p) - 1):
        a = ((p[t + 1, 0] - p[t, 0]) / dt - (p[t, 0] - p[t - 1, 0]) / dt) / dt
        a[1] = max(a[1], 0.0)
        acc.append(np.linalg.norm(a))
    top = max(acc)
    if top == 0: return 0.0
    score = 0.0
    for t in range(1, len(p) - 1):
        v = [np.linalg.norm(p[t + 1, j][[0, 2]] - p[t, j][[0, 2]]) for j in (7, 10, 8, 11)]
        score += min(v[0], v[1]) * min(v[2], v[3]) * acc[t - 1] / top
    return score / (len(p) - 2)


def foot_sliding_loop(joints, floor: float | None = None, height_tol: float = CONTACT_HEIGHT_TOL) -> float:
    "Oracle for `foot_sliding`: frame by frame, foot joint by foot joint."
    floor, height_tol = _contact_args(floor, height_tol)
    p = as_joints(joints, min_frames=2)
    rest = rest_joints()
    low = min(rest[j, 1] for j in FOOT_JOINTS)
    floor = min(p[t, j, 1] for t in range(len(p)) for j in FOOT_JOINTS) if floor is None else floor
    touching = lambda t, j: p[t, j, 1] - floor < (rest[j, 1] - low) + height_tol
    moves = [np.linalg.norm(p[t, j][[0, 2]] - p[t - 1, j][[0, 2]]) for t in range(1, len(p)) for j in FOOT_JOINTS
             if touching(t, j) and touching(t - 1, j)]
    if not moves: raise ValueError("foot sliding: no foot joint touches the floor in two consecutive frames")
    return 1000 * sum(moves) / len(moves)


def boundary_jerk_loop(joints, chunk: int, offset: int | None = None, fps: float = EVAL_FPS) -> float:
    "Oracle for `boundary_jerk`: stencil by stencil."
    fps, chunk = _fps(fps), check_number("chunk", chunk, 1, integer=True)
    p = as_joints(joints, min_frames=4)
    offset = chunk if offset is None else check_number("offset", offset, 0, integer=True)
    bounds = [b for b in range(offset, len(p), chunk) if b > 0]
    at, inside = [], []
    for s in range(len(p) - 3):
        jerk = np.mean([np.linalg.norm(p[s + 3, j] - 3 * p[s + 2, j] + 3 * p[s + 1, j] - p[s, j]) for j in range(N_JOINTS)]) * fps ** 3
        (at if any(s < b <= s + 3 for b in bounds) else inside).append(jerk)
    if not at or not inside: raise ValueError(f"a dance of {len(p)} frames with chunk={chunk}, offset={offset}: need both boundary and interior frames")
    a, i = sum(at) / len(at), sum(inside) / len(inside)
    if i == 0:
        if a == 0: return 1.0
        raise ValueError("boundary jerk: no jerk inside the chunks but some at their boundaries; the ratio is unbounded")
    return a / i
