#!/usr/bin/env python
"""How much of the demo model's Beat Align do its beat columns give for free?

The demo preset reads the `toy_phase` music features, whose columns include a beat one-hot and the beat phase, taken
from the same beats that Beat Align scores against. This control generates dances to the songs of
`bench_sampling.py` (synthesized, starting at 95-140 BPM, changing tempo every few bars) under three conditions and
scores every dance against the song's own beats:
  * as trained: the song's own features;
  * other beats: the song's features with the beat columns (one-hot and phase) of another song;
  * only its beats: another song's features with this song's beat columns.
If the model danced only to its beat columns, "only its beats" would score like "as trained" and "other beats" like
chance. Means with 95 % t-intervals over songs x seeds.

    python benchmarks/experiments/beat_control.py                 # 4 songs x 2 seeds x 20 s, about 4 minutes on 2 cores
    python benchmarks/experiments/beat_control.py --seeds 3 --seconds 30
"""
import argparse, sys, time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # benchmarks/: bench_common, the shared helpers
from bench_common import machine
from longdancediff.cli import bundled_checkpoint
from longdancediff.toy import toy_dance, frame_loudness, TOY_TEMPO_SPREAD, TOY_TEMPO_JUMP, TOY_SECTION_BARS
from longdancediff.evaluate import mean_interval
from longdancediff.metrics import beat_align
from longdancediff.music import music_features, feature_slices, beat_column
from longdancediff.toy_music import synth_music
from longdancediff.sampling import generate, load_dance_model

BPMS = (95, 110, 125, 140)          # as bench_sampling.py

def ci(xs) -> str:
    "'mean ± half-width' of the 95 % t interval (`evaluate.mean_interval`)."
    m, h = mean_interval(xs)
    return f"{m:.3f} ± {h:.3f}"

def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--checkpoint", default=None); ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--seconds", type=float, default=20.0); ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    print("machine:", machine())
    dm = load_dance_model(a.checkpoint or bundled_checkpoint()); c = dm.config
    sl = feature_slices(c.feature_set)
    if "beat_phase" not in sl: raise SystemExit(f"feature set {c.feature_set!r} has no beat-phase columns: nothing to control")
    cols = np.r_[sl["beat"].start:sl["beat"].stop, sl["beat_phase"].start:sl["beat_phase"].stop]
    songs = []
    for i, bpm in enumerate(BPMS):
        audio, sr, beat_times = synth_music(bpm, a.seconds + 2, seed=7 + i, tempo_spread=TOY_TEMPO_SPREAD,
                                            tempo_jump=TOY_TEMPO_JUMP, section_bars=TOY_SECTION_BARS)
        f = music_features(audio, sr, feature_set=c.feature_set)
        n = len(f)
        songs.append((f, np.flatnonzero(f[:, beat_column(c.feature_set)] > 0.5),
                      toy_dance(beat_times, n, seed=7 + i, loudness=frame_loudness(audio, sr, n))))
    N = int(round(a.seconds * c.fps))
    scores = {k: [] for k in ("as trained", "other beats", "only its beats", "toy truth", "chance (another song's truth)")}
    t0 = time.perf_counter()
    for i, (f, beats, gt) in enumerate(songs):
        g, _, other_gt = songs[(i + 1) % len(songs)]
        m = min(len(f), len(g)); f, g = f[:m], g[:m]
        other = f.copy(); other[:, cols] = g[:, cols]
        only = g.copy(); only[:, cols] = f[:, cols]
        b = beats[beats < N]
        for name, feats in (("as trained", f), ("other beats", other), ("only its beats", only)):
            for d in generate(dm, [feats] * a.seeds, seconds=a.seconds, seed=list(range(a.seeds))):
                scores[name].append(beat_align(d.joints, b))
        scores["toy truth"].append(beat_align(gt.joints[:N], b))
        scores["chance (another song's truth)"].append(beat_align(other_gt.joints[:N], b))
    wall = time.perf_counter() - t0
    print(f"\nBeat Align against each song's own beats; {len(BPMS)} songs x {a.seeds} seeds x {a.seconds:g} s; "
          f"means with 95 % intervals\n")
    for k, v in scores.items(): print(f"  {k:32s} {ci(v) if len(v) > 1 else f'{v[0]:.3f}'}   (n = {len(v)})")
    s = {k.split(" (")[0]: np.mean(v) for k, v in scores.items()}
    print(f"\n{wall:.0f} s")
    print(f"summary: as trained {s['as trained']:.3f}, other beats {s['other beats']:.3f}, only its beats "
          f"{s['only its beats']:.3f}, truth {s['toy truth']:.3f}, chance {s['chance']:.3f}")

if __name__ == "__main__":
    main()
