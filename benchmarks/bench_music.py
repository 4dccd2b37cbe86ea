#!/usr/bin/env python
"""Benchmark of longdancediff.music: beat accuracy on synthesized clips and feature-extraction speed.

Accuracy: clips from `synth_music` spread over 80-135 BPM and all GENRES; beats from `detect_beats`
against the true beats, beat F-measure with a 70 ms window (mir_eval.beat.f_measure, which ignores
the first 5 s, and our `beat_f_measure`), tempo error, octave errors (detected/true near 2, 1/2,
3/2 or 2/3) counted separately.
Speed: real-time factor (seconds of audio per wall second) of `music_features` on one clip read
from a wav file, uncached and cached, per feature set; with --reference also the unoptimized
reference pipeline (librosa.effects.hpss), for comparison.

    python benchmarks/bench_music.py --quick          # 20 clips x 12 s, 60-s speed clip
    python benchmarks/bench_music.py                  # 40 clips x 30 s, 180-s speed clip
    python benchmarks/bench_music.py --no-accuracy --speed-seconds 180 --reference
"""
import argparse, os, tempfile, time
from pathlib import Path

import numpy as np

from longdancediff.music import (GENRES, SR, HOP, FEATURE_SETS, synth_music, detect_beats, beat_f_measure,
                                 music_features, write_wav)


def octave_error(est: float, true: float) -> bool:
    "True when est/true is close (2 %) to 2, 1/2, 3/2 or 2/3."
    r = est / true
    return any(abs(r / m - 1) < 0.02 for m in (2.0, 0.5, 1.5, 2 / 3))


def accuracy(n_clips: int, seconds: float):
    try:
        import mir_eval
    except ImportError:
        mir_eval = None
    rows = []
    print(f"{'bpm':>6} {'genre':7} {'seed':>4} {'detected':>8} {'err %':>6} {'F(mir_eval)':>11} {'F(ours)':>7}")
    for i in range(n_clips):
        bpm = 80 + 55 * i / max(n_clips - 1, 1)
        genre, seed = GENRES[i % len(GENRES)], 1000 + i
        audio, _, truth = synth_music(bpm, seconds, seed=seed, genre=genre)
        est, beats = detect_beats(audio)
        f_ours = beat_f_measure(truth, beats)
        f_mir = (mir_eval.beat.f_measure(mir_eval.beat.trim_beats(truth), mir_eval.beat.trim_beats(beats), 0.07)
                 if mir_eval else float("nan"))
        err = 100 * (est / bpm - 1)
        rows.append((bpm, est, err, f_mir, f_ours, octave_error(est, bpm)))
        print(f"{bpm:6.1f} {genre:7} {seed:4d} {est:8.2f} {err:6.2f} {f_mir:11.3f} {f_ours:7.3f}"
              + ("  octave error" if rows[-1][5] else ""), flush=True)
    r = np.array([x[:5] for x in rows], dtype=float)
    octave = np.array([x[5] for x in rows])
    within = np.abs(r[:, 2]) < 2.0
    f = r[:, 3] if mir_eval else r[:, 4]
    print(f"\nclips {n_clips} x {seconds:g} s | median F {np.median(f):.3f} (min {f.min():.3f}) | "
          f"tempo within 2 %: {within.mean() * 100:.0f} % | octave errors: {int(octave.sum())} | "
          f"other tempo errors: {int((~within & ~octave).sum())} | median |tempo err| {np.median(np.abs(r[:, 2])):.2f} %")
    return float(np.median(f)), float(within.mean())


def reference_paper(y):
    "The reference extraction, call for call (slow HPSS)."
    import librosa
    mel_db = librosa.power_to_db(librosa.feature.melspectrogram(y=y, sr=SR), ref=np.max)
    mfcc = librosa.feature.mfcc(S=mel_db)
    yh, yp = librosa.effects.hpss(y)
    chroma = librosa.feature.chroma_cqt(y=yh, sr=SR, n_octaves=7)
    env = librosa.onset.onset_strength(y=yp, aggregate=np.median, sr=SR)
    tg = librosa.feature.tempogram(onset_envelope=env, sr=SR, hop_length=HOP)
    _, beats = librosa.beat.beat_track(onset_envelope=env, sr=SR, hop_length=HOP)
    onehot = np.zeros(len(env)); onehot[beats] = 1
    return np.concatenate([mfcc, librosa.feature.delta(mfcc, width=3), chroma, env[None], onehot[None], tg], 0).T


def speed(seconds: float, sets, reference: bool):
    audio, _, _ = synth_music(120, seconds, seed=7, genre="rock")
    out = {}
    with tempfile.TemporaryDirectory() as d:
        path = write_wav(Path(d) / "clip.wav", audio)
        music_features(audio[: 5 * SR])  # warm up numba / FFT plans
        print(f"load average before: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores "
              "(wall-clock figures slow down when other jobs share the cores; CPU time does not)")
        for fs in sets:
            t0, c0 = time.perf_counter(), time.process_time()
            F = music_features(path, feature_set=fs, cache_dir=Path(d) / "cache")
            t_unc, c_unc = time.perf_counter() - t0, time.process_time() - c0
            t0 = time.perf_counter(); F2 = music_features(path, feature_set=fs, cache_dir=Path(d) / "cache")
            t_c = time.perf_counter() - t0
            assert np.array_equal(F, F2)
            out[fs] = (seconds / t_unc, seconds / t_c, seconds / c_unc)
            print(f"{fs:9} ({FEATURE_SETS[fs]:3d}-d, {F.shape[0]} frames): uncached {t_unc:6.2f} s wall = {seconds / t_unc:6.1f}x "
                  f"real time ({c_unc:5.2f} s CPU = {seconds / c_unc:5.1f}x); cached {t_c * 1000:6.1f} ms = {seconds / t_c:8.0f}x",
                  flush=True)
        if reference:
            y = audio
            t0, c0 = time.perf_counter(), time.process_time()
            R = reference_paper(y)
            t_ref, c_ref = time.perf_counter() - t0, time.process_time() - c0
            same = np.array_equal(music_features(y), R[: len(y) // HOP].astype(np.float32))
            print(f"reference pipeline (librosa.effects.hpss, no file I/O): {t_ref:6.2f} s wall = {seconds / t_ref:5.1f}x "
                  f"({c_ref:5.2f} s CPU = {seconds / c_ref:5.1f}x); identical to ours: {same}")
        print(f"load average after: {os.getloadavg()[0]:.2f}")
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="20 clips x 12 s and a 60-s speed clip")
    ap.add_argument("--clips", type=int, default=None)
    ap.add_argument("--seconds", type=float, default=None, help="length of each accuracy clip")
    ap.add_argument("--speed-seconds", type=float, default=None, help="length of the speed clip (180 = 3 min)")
    ap.add_argument("--sets", default="paper", help="comma-separated feature sets to time, or 'all'")
    ap.add_argument("--no-accuracy", action="store_true")
    ap.add_argument("--reference", action="store_true", help="also time the unoptimized reference pipeline")
    a = ap.parse_args()
    clips = a.clips or (20 if a.quick else 40)
    secs = a.seconds or (12.0 if a.quick else 30.0)
    speed_secs = a.speed_seconds or (60.0 if a.quick else 180.0)
    sets = list(FEATURE_SETS) if a.sets == "all" else a.sets.split(",")
    summary = []
    if not a.no_accuracy:
        f, within = accuracy(clips, secs)
        summary.append(f"beat F median {f:.3f} ({clips} clips x {secs:g} s), tempo within 2 % on {within * 100:.0f} %")
    print()
    rt = speed(speed_secs, sets, a.reference)
    summary += [f"{fs} {u:.1f}x real time uncached ({cpu:.1f}x per CPU second), {c:.0f}x cached ({speed_secs:g}-s clip)"
                for fs, (u, c, cpu) in rt.items()]
    print("\nSUMMARY: " + "; ".join(summary))


if __name__ == "__main__":
    main()
