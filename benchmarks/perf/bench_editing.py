#!/usr/bin/env python
"""Benchmark of editing (longdancediff.editing): keyframes, a given upper body and a root path, made by a trained model.

For each form and each of --seeds seeds (the source of the edit is another dance of the same model to the same music),
over --seconds of the demo track (or --music):
  * err: the largest difference at what is given (rotation-matrix entries for poses, metres for the root): ~1e-7 means
    held exactly;
  * free speed: mean speed (m/s) of what is not given (the legs for an upper-body edit, the body around the pelvis for
    a path, every joint between keyframes) over the same in the free dance (1 = moves as much as an unedited dance);
  * seam jerk: jerk within 3 frames of where a given span starts or ends over the jerk elsewhere (`seam_jerk`; 1 = as
    smooth there as anywhere), beside the same for the free dance at the same frames;
  * peak: the largest speed (m/s) of the body around the pelvis, a glitch detector (free dances of the bundled model peak at about 5 m/s);
  * freezing: `freezing_rate` of the edited dance.
Two control rows: keyframes held hard (ease=0), and a root path twice as wide (1.2 m) as the toy data's root ever
wanders. Means with 95 % t-intervals over the seeds.

    python benchmarks/perf/bench_editing.py               # 5 seeds x 10 s, about 2 minutes on 2 cores
    python benchmarks/perf/bench_editing.py --seeds 3 --seconds 6
"""
import argparse, os, time
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # benchmarks/: bench_common, the shared helpers
from bench_common import machine
from longdancediff.cli import bundled_checkpoint, bundled_music
from longdancediff.evaluate import mean_interval
from longdancediff.editing import body_part, constraint_edges, joint_indices, keyframes, root_path, seam_jerk
from longdancediff.metrics import freezing_rate
from longdancediff.music import music_features
from longdancediff.sampling import generate, load_dance_model
from longdancediff.skeleton import axis_angle_to_matrix


def R(p): return axis_angle_to_matrix(torch.as_tensor(p)).numpy()

def speed(j, fps): return float(np.linalg.norm(np.diff(j, axis=0), axis=-1).mean() * fps)

def ci(xs) -> str:
    "'mean ± half-width' of the 95 % t interval (`evaluate.mean_interval`); the mean alone for one number."
    m, h = mean_interval(xs)
    return f"{m:.3g}" if np.isnan(h) else f"{m:.3g} ± {h:.2g}"

def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--checkpoint", default=None); ap.add_argument("--music", default=None)
    ap.add_argument("--seeds", type=int, default=5); ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    print("machine:", machine())
    dm = load_dance_model(a.checkpoint or bundled_checkpoint()); c = dm.config; fps = c.fps
    feats = music_features(a.music or bundled_music(), feature_set=c.feature_set, duration=a.seconds + c.music_len / fps)
    N = int(round(a.seconds * fps)); S = a.seconds
    tt = np.arange(N) / fps
    times = [S * f for f in (0.25, 0.5, 0.75)]
    ui, li = joint_indices("upper"), joint_indices("lower")
    rows = {k: {m: [] for m in ("err", "free", "seam", "seam_free", "peak", "freeze")} for k in
            ("keyframes", "upper body", "root path", "keyframes, ease=0 (control)", "root path 1.2 m (control)")}
    t0, n_dances, peaks = time.perf_counter(), 0, []
    for s in range(a.seeds):
        free, src = generate(dm, feats, seconds=S, seed=[100 + s, 200 + s])
        eight = lambda w: np.stack([w * np.sin(2 * np.pi * tt / S), np.full(N, free.trans[0, 1]), w / 2 * np.sin(4 * np.pi * tt / S)], 1)
        paths = {"root path": eight(0.3), "root path 1.2 m (control)": eight(0.6)}      # 0.6 m and 1.2 m wide
        edits = {"keyframes": keyframes(src, times, N), "upper body": body_part(src, "upper", N, start=0.1 * S, end=0.9 * S),
                 "root path": root_path(paths["root path"], N), "keyframes, ease=0 (control)": keyframes(src, times, N, ease=0),
                 "root path 1.2 m (control)": root_path(paths["root path 1.2 m (control)"], N)}
        out = dict(zip(edits, generate(dm, feats, seconds=S, seed=100 + s, constraints=list(edits.values()))))
        n_dances += 2 + len(edits)
        peaks.append(float((np.linalg.norm(np.diff(free.joints - free.joints[:, :1], axis=0), axis=-1).mean(-1) * fps).max()))
        for k, d in out.items():
            r = rows[k]
            if k.startswith("keyframes"):
                f = [int(round(t * fps)) for t in times]
                r["err"].append(max(np.abs(R(d.poses[f]) - R(src.poses[f])).max(), np.abs(d.trans[f, 1] - src.trans[f, 1]).max()))
                r["free"].append(speed(d.joints, fps) / speed(free.joints, fps))
            elif k == "upper body":
                g = slice(int(0.1 * N), int(0.9 * N))
                r["err"].append(np.abs(R(d.poses[g][:, ui]) - R(src.poses[g][:, ui])).max())
                r["free"].append(speed(d.joints[g][:, li], fps) / speed(free.joints[g][:, li], fps))
            else:
                r["err"].append(np.abs(d.trans - paths[k]).max())
                r["free"].append(speed(d.joints - d.joints[:, :1], fps) / speed(free.joints - free.joints[:, :1], fps))
            e = constraint_edges(edits[k])
            r["seam"].append(seam_jerk(d.joints, e)); r["seam_free"].append(seam_jerk(free.joints, e))
            r["peak"].append(float((np.linalg.norm(np.diff(d.joints - d.joints[:, :1], axis=0), axis=-1).mean(-1) * fps).max()))
            r["freeze"].append(freezing_rate(d.joints))
    wall = time.perf_counter() - t0
    print(f"\n{a.seeds} seeds x {S:g} s of {os.path.basename(str(a.music or bundled_music()))}; means with 95 % intervals\n")
    print(f"{'form':30s} {'err at given':>13s} {'free speed':>13s} {'seam jerk':>13s} {'free dance there':>17s} {'peak m/s':>12s} {'freezing':>9s}")
    for k, r in rows.items():
        print(f"{k:30s} {np.max(r['err']):13.1e} {ci(r['free']):>13s} {ci(r['seam']):>13s} {ci(r['seam_free']):>17s} "
              f"{ci(r['peak']):>12s} {ci(np.array(r['freeze']) * 100) + ' %':>9s}")
    print(f"\n{n_dances} dances of {S:g} s in {wall:.0f} s ({n_dances * S / wall:.2f} s of dance per second)")
    keep = {k: r for k, r in rows.items() if "control" not in k}
    print(f"free dances peak at {ci(peaks)} m/s around the pelvis")
    seams = ", ".join(f"{k} {np.mean(r['seam']):.2f}" for k, r in keep.items())
    hard = np.mean(rows["keyframes, ease=0 (control)"]["seam"])
    print(f"summary: given parts held to {max(max(r['err']) for r in keep.values()):.1e}; seam jerk {seams} "
          f"(hard keyframes {hard:.2f}); freezing {max(max(r['freeze']) for r in keep.values()):.0%}")

if __name__ == "__main__":
    main()
