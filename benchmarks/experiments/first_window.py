#!/usr/bin/env python
"""The first seconds of a generated dance: lead_in='silence' (the old start) against 'mirror'.

With the seed before the music (keep_seed=False, the built-in idle seed), the first chunk's music window is mostly
padding (100 of 120 frames at the demo preset, 220 of 240 at the paper preset), while a training window has at most
music_len - past_len - future_len padded frames (40 at the demo preset). lead_in='mirror' gives the seed the song's
first frames mirrored, so the first window has no more padding than training saw. This benchmark generates dances with
the bundled demo model to the bundled demo track (and, with --songs, synthesized songs), several seeds each, and
compares per segment:
  * speed: mean joint speed, m/s;
  * still: the fraction of 60-frame sub-sequences that the freezing rate calls frozen;
  * BA: Beat Align (music-beat average) against the song's own beats;
over the opening segment (default the first 2 s, where 'silence' windows hold more padding than any training window)
and the next segment of the same length (a control: both starts should agree there). Means with 95 % t-intervals
over songs x seeds, per start; then, since both starts make the same dances but for the start (same song, seed and
noise), the paired difference mirror - silence, over the dances and with the song as the unit (each song's mean
difference: a song's seeds share its music, so that interval is the one that speaks for other songs).

    python benchmarks/experiments/first_window.py                  # demo track x 8 seeds
    python benchmarks/experiments/first_window.py --seeds 16 --songs 7      # 8 songs x 16 seeds; about 2 minutes on one thread
    python benchmarks/experiments/first_window.py --seeds 16 --songs 7 --checkpoint benchmarks/models/demo_full.pt \
        --out benchmarks/results/first_window_full.json          # the full-attention demo model
"""
import argparse, json, os, platform, time
from pathlib import Path
import sys

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # benchmarks/: bench_common, the shared helpers
from bench_common import command_line, machine, run_start, store_result
from longdancediff.cli import bundled_checkpoint, bundled_music
from longdancediff.metrics import beat_align, freezing_rate
from longdancediff.music import beat_column, music_features
from longdancediff.toy_music import synth_music
from longdancediff.sampling import LEAD_INS, generate, load_dance_model, training_padding, window_padding

OUT = Path(__file__).resolve().parents[1] / "results" / "first_window.json"


def ci(xs) -> tuple[float, float]:
    "Mean and the half-width of its 95 % t-interval."
    from longdancediff.evaluate import mean_interval
    return mean_interval(xs)


def segment_scores(joints: np.ndarray, beats: np.ndarray, lo: int, hi: int, fps: float) -> dict:
    "speed (m/s), still (fraction of frozen 60-frame windows) and BA of frames [lo, hi) of one dance `(T, 24, 3)`."
    j = joints[lo:hi]
    speed = float(np.linalg.norm(np.diff(j, axis=0), axis=-1).mean() * fps)
    still = float(freezing_rate(j))
    b = beats[(beats >= lo) & (beats < hi)] - lo
    ba = float(beat_align(j, b)) if len(b) else float("nan")
    return dict(speed=speed, still=still, BA=ba)


def paired_differences(rows: dict, n_songs: int) -> dict:
    """Per segment and score, mirror minus silence over the dances both starts made (same song and seed, same order,
    songs one after another): the mean over dances with its 95 % interval and n (dances where either score is undefined,
    no beat in the segment, left out), and the same with the song as the unit (each song's mean difference; the seeds
    of one song share its music, so this interval is the one that speaks for other songs)."""
    out = {}
    for part in ("opening", "control"):
        out[part] = {}
        for k in ("speed", "still", "BA"):
            d = np.array(rows["mirror"][part][k]) - np.array(rows["silence"][part][k])
            by_song = [float(np.nanmean(x)) for x in np.array_split(d, n_songs) if np.isfinite(x).any()]
            d = d[np.isfinite(d)]
            m, h = ci(d)
            cell = dict(mean=m, lo=m - h, hi=m + h, n=int(len(d)), by_song=by_song)
            if len(by_song) > 1:
                ms, hs = ci(by_song)
                cell.update(song_lo=ms - hs, song_hi=ms + hs)
            out[part][k] = cell
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--checkpoint", default=None, help="default: the bundled demo model")
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--songs", type=int, default=0, help="synthesized songs besides the demo track")
    ap.add_argument("--segment", type=float, default=2.0, help="seconds in each segment (opening, control)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--out", default=str(OUT))
    a = ap.parse_args()
    start = run_start()
    torch.set_num_threads(a.threads)
    print("machine:", machine())
    dm = load_dance_model(a.checkpoint or bundled_checkpoint()); c = dm.config
    seg = int(round(a.segment * c.fps)); n = 2 * seg
    span = 2 * a.segment + c.music_len / c.fps + 1                 # the seconds the dances hear, and a window beyond
    songs = [("demo track", music_features(bundled_music(), feature_set=c.feature_set, duration=span))]
    for i in range(a.songs):
        audio, sr, _ = synth_music(100 + 15 * i, span, seed=21 + i)
        songs.append((f"synth {100 + 15 * i} bpm", music_features(audio, sr, feature_set=c.feature_set)))
    col = beat_column(c.feature_set)
    pad = {lead: window_padding(0, c, n, lead) for lead in LEAD_INS}
    print(f"preset {c.preset}: music window {c.music_len}, first chunk padded {pad} frames; training at most {training_padding(c)}")
    rows = {lead: {part: {k: [] for k in ("speed", "still", "BA")} for part in ("opening", "control")} for lead in LEAD_INS}
    t0 = time.perf_counter()
    for name, f in songs:
        beats = np.flatnonzero(f[:, col] > 0.5)
        for lead in LEAD_INS:
            print(f"  {name}, lead_in={lead!r}: {a.seeds} dances", flush=True)
            ds = generate(dm, [f] * a.seeds, seconds=n / c.fps, seed=list(range(a.seeds)), lead_in=lead)
            for d in ds:
                for part, lo in (("opening", 0), ("control", seg)):
                    for k, v in segment_scores(d.joints, beats, lo, lo + seg, c.fps).items(): rows[lead][part][k].append(v)
    wall = time.perf_counter() - t0
    print(f"\n{len(songs)} song(s) x {a.seeds} seeds; opening = frames [0, {seg}), control = [{seg}, {n}); "
          f"means with 95 % t-intervals (n = {len(songs) * a.seeds})\n")
    print(f"{'lead_in':9s} {'segment':8s} {'speed m/s':>16s} {'still':>16s} {'BA':>16s}")
    summary = {}
    for lead in LEAD_INS:
        for part in ("opening", "control"):
            cells = {k: ci([x for x in v if np.isfinite(x)]) for k, v in rows[lead][part].items()}
            summary[f"{lead}/{part}"] = {k: dict(mean=m, ci95=h) for k, (m, h) in cells.items()}
            print(f"{lead:9s} {part:8s} " + " ".join(f"{m:8.3f} ± {h:5.3f}" for m, h in cells.values()))
    paired = paired_differences(rows, len(songs))
    print(f"\nmirror - silence, paired (the same song and seed; only the start differs): the mean and its 95 % t-interval "
          f"over the dances" + (f", then over the {len(songs)} songs' means (the song as the unit)" if len(songs) > 1 else ""))
    for part, cells in paired.items():
        for k, v in cells.items():
            print(f"  {part:8s} {k:6s} {v['mean']:+7.3f} [{v['lo']:+.3f}, {v['hi']:+.3f}] (n = {v['n']})"
                  + (f"   by song [{v['song_lo']:+.3f}, {v['song_hi']:+.3f}]" if "song_lo" in v else ""))
    print(f"\n{wall:.0f} s")
    result = dict(command=command_line(script=__file__),
                  checkpoint="bundled demo" if a.checkpoint is None else str(a.checkpoint), preset=c.preset,
                  songs=[s for s, _ in songs], seeds=a.seeds, segment_frames=seg, first_window_padding=pad,
                  training_padding=training_padding(c), summary=summary, paired=paired, per_dance=rows, seconds=wall,
                  machine=f"{platform.node()}, {os.cpu_count()} cores, {a.threads} threads")
    store_result(a.out, result, start, script=__file__)
    print("wrote", a.out)


if __name__ == "__main__":
    main()
