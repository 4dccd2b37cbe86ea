"""Data benchmark: toy-data generation speed, loader speed, and the toy dances' beat alignment and foot sliding.

    python benchmarks/perf/bench_data.py --quick          # 8 dances of 12 s (about a minute on a busy laptop)
    python benchmarks/perf/bench_data.py                  # 64 dances of 30 s, the default toy set

Prints one line per measurement and a one-line summary at the end. Figures:
* generation: seconds of dance written per wall-clock second by `make_toy_dataset` (music synthesis, wav
  and pickle writing included), and by the choreographer `toy_dance` alone;
* loading: the AIST++ index with safe unpickling of every motion (sequences/s); building the training windows
  (load, encode, cut) with music features, first computing them and then from the feature cache
  (sequences/s, frames/s); and iterating the windows through a torch DataLoader (windows/s);
* beat hits: the fraction of kinematic beats (local minima of the mean joint speed, Gaussian sigma = 5 frames)
  within 2 frames of a music beat, per dance (target >= 0.8); against the synthesizer's beats, and for
  information against the beats that librosa tracks in the written audio (feature column "beat");
* foot sliding: mean horizontal displacement of foot joints labelled in contact, mm/frame (target < 1).
"""
import argparse
import json
import tempfile
import time
from pathlib import Path
import sys

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # benchmarks/: bench_common, the shared helpers
from bench_common import machine
from longdancediff import aist, toy, windows
from longdancediff.music import beat_column, music_features
from longdancediff.skeleton import forward_kinematics


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="8 dances of 12 s instead of 64 of 30 s")
    ap.add_argument("--n", type=int, help="number of dances (overrides --quick)")
    ap.add_argument("--seconds", type=float, help="seconds per dance (overrides --quick)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--feature-set", default="toy", help="music features for the windows (toy, baseline, paper)")
    args = ap.parse_args(argv)
    n = args.n or (8 if args.quick else 64)
    seconds = args.seconds or (12.0 if args.quick else 30.0)
    print("machine:", machine())
    print(f"bench_data: {n} toy dances of {seconds:g} s, seed {args.seed}, torch threads {torch.get_num_threads()}")

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        t = time.perf_counter()
        root = toy.make_toy_dataset(tmp / "toy", n=n, seconds=seconds, seed=args.seed, progress=False)
        gen = time.perf_counter() - t
        print(f"generation (make_toy_dataset): {gen:.1f} s wall, {n * seconds / gen:.1f} s of dance per wall second")
        info = json.loads((root / "toy_info.json").read_text())

        T = int(round(seconds * 60))
        t = time.perf_counter()
        for i in range(n):
            toy.toy_dance(info["music"][list(info["music"])[i % len(info["music"])]]["beats"], T, seed=i)
        dance = time.perf_counter() - t
        print(f"generation (toy_dance only): {n * seconds / dance:.1f} s of dance per wall second")

        t = time.perf_counter()
        every = aist.AISTPP(root, "all")
        motions = {s.name: s.load_motion() for s in every}
        load = time.perf_counter() - t
        print(f"loading (AIST++ index + safe unpickling, all splits): {len(motions) / load:.0f} sequences/s")

        cache = tmp / "features"
        kw = dict(music_len=60, past_len=30, future_len=10, stride=10, feature_set=args.feature_set,
                  cache_dir=cache, progress=False)
        t = time.perf_counter(); ds = windows.DanceWindows(root, "train", **kw); cold = time.perf_counter() - t
        t = time.perf_counter(); ds = windows.DanceWindows(root, "train", **kw); warm = time.perf_counter() - t
        frames = sum(len(x) for x in ds.motions)
        ds.fit_normalizers()
        print(f"windows ({args.feature_set} features, train split): {len(ds)} windows from {len(ds.motions)} sequences; "
              f"built in {cold:.1f} s with features computed, {warm:.2f} s with features cached "
              f"= {len(ds.motions) / warm:.1f} sequences/s, {frames / warm:.0f} frames/s (load, encode, slice)")
        t = time.perf_counter()
        nb = sum(1 for _ in torch.utils.data.DataLoader(ds, batch_size=64, shuffle=True))
        it = time.perf_counter() - t
        print(f"windows through a DataLoader (batch 64, {nb} batches): {len(ds) / it:.0f} windows/s")

        hits, hits_lib, slide = [], [], []
        for s in every:
            m = motions[s.name]
            J = forward_kinematics(torch.from_numpy(m.poses), torch.from_numpy(m.trans))[0].numpy()
            beats = np.round(np.asarray(info["music"][s.music_id]["beats"]) * 60).astype(int)
            c = toy.dance_checks(J, beats[beats < len(J)])
            hits.append(c["beat_hits"]); slide.append(c["slide_mm"])
            F = music_features(s.music_path, feature_set="toy", cache_dir=cache)
            hits_lib.append(toy.dance_checks(J, np.flatnonzero(F[:len(J), beat_column("toy")] > 0.5))["beat_hits"])
        hits, hits_lib, slide = map(np.array, (hits, hits_lib, slide))
        print(f"beat hits (synthesizer beats, <= 2 frames): mean {hits.mean():.3f}, min {hits.min():.3f} over {len(hits)} dances")
        print(f"beat hits (librosa-tracked beats of the wav, <= 2 frames): mean {hits_lib.mean():.3f}, min {hits_lib.min():.3f}")
        print(f"foot sliding in contact: mean {slide.mean():.3f} mm/frame, max {slide.max():.3f} mm/frame")

    ok = lambda b: "OK" if b else "MISSED"
    print(f"SUMMARY bench_data: generation {n * seconds / gen:.1f} s-dance/s (choreographer alone {n * seconds / dance:.0f}); "
          f"loader {len(ds.motions) / warm:.1f} seq/s ({frames / warm:.0f} frames/s, features cached); windows {len(ds) / it:.0f}/s; beat hits {hits.mean():.3f} "
          f"(min {hits.min():.3f}, target >= 0.8 {ok(hits.min() >= 0.8)}); foot sliding {slide.mean():.3f} mm/frame "
          f"(max {slide.max():.3f}, target < 1 {ok(slide.max() < 1)})")


if __name__ == "__main__":
    main()
