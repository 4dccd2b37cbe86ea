#!/usr/bin/env python
"""Benchmark of longdancediff.music: beat accuracy on synthesized clips and feature-extraction speed.

Accuracy: clips from `synth_music` spread over 80-135 BPM and all GENRES; beats from `detect_beats`
against the true beats, beat F-measure with a 70 ms window (mir_eval.beat.f_measure, which ignores
the first 5 s, and our `beat_f_measure`), tempo error, octave errors (detected/true near 2, 1/2,
3/2 or 2/3) counted separately.
Speed: real-time factor (seconds of audio per second) of `music_features` on one clip read from a
wav file, uncached and cached, per feature set; then the 438-d paper set from an array against the
plain librosa pipeline (`reference_paper`, librosa's own HPSS, tuning and STFTs), both timed in the
same process, with 1 and with 2 threads (each in a fresh process whose BLAS/OpenMP/numba pools are
limited to that many, ours with `workers=` the same), wall clock and CPU time, their ratio and the
largest difference between the two outputs. Wall-clock figures slow down when other jobs share the
cores (the load average is printed); CPU time does so much less.

    python benchmarks/perf/bench_music.py --quick                              # 20 clips x 12 s, 60-s speed clip
    python benchmarks/perf/bench_music.py                                      # 40 clips x 30 s, 180-s speed clip
    python benchmarks/perf/bench_music.py --no-accuracy --speed-seconds 60     # speed only
    python benchmarks/perf/bench_music.py --profile --speed-seconds 60         # where the time goes
"""
import argparse, os, subprocess, sys, tempfile, time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # benchmarks/: bench_common, the shared helpers
from bench_common import machine
from longdancediff.music import (SR, HOP, FEATURE_SETS, BEAT_COLUMN, detect_beats, music_features, write_wav, feature_slices)
from longdancediff.toy_music import GENRES, synth_music, beat_f_measure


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
    "The reference extraction, call for call, in plain librosa (its own HPSS, tuning and STFTs): (T + 1, 438) float64."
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


def _mean_ci(xs) -> str:
    "'mean +- half-width of the 95 % interval (Student t)' of the numbers `xs`."
    from longdancediff.evaluate import mean_interval
    m, h = mean_interval(xs)
    return f"{m:.1f}" if np.isnan(h) else f"{m:.1f} +- {h:.1f}"

def _timed(f, repeats: int):
    "(result, best wall s, median wall s, best CPU s, all wall s, all CPU s) of `repeats` calls of f()."
    walls, cpus = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        out = f()
        walls.append(time.perf_counter() - t0); cpus.append(time.process_time() - c0)
    return out, min(walls), float(np.median(walls)), min(cpus), walls, cpus


def speed_paper(seconds: float, threads: int, repeats: int):
    """Ours (`music_features(..., workers=threads)`, uncached, from an array) against `reference_paper`, in this process,
    on one synthesized clip. Prints real-time factors (seconds of audio per second), their ratio and the largest difference."""
    audio, _, _ = synth_music(120, seconds, seed=7, genre="rock")
    music_features(audio[: 5 * SR], workers=threads); reference_paper(audio[: 5 * SR])   # compile / warm up, untimed
    load0 = os.getloadavg()[0]
    F, w_ours, wm_ours, c_ours, ws_ours, cs_ours = _timed(lambda: music_features(audio, workers=threads), repeats)
    R, w_ref, wm_ref, c_ref, ws_ref, cs_ref = _timed(lambda: reference_paper(audio), repeats)
    R = R[: len(F)].astype(np.float32)                 # librosa's extra end frame dropped, stored as float32 like ours
    diff = np.abs(F.astype(np.float64) - R)
    rel = max(float(diff[:, sl].max() / max(np.abs(R[:, sl]).max(), 1e-30)) for sl in feature_slices().values())
    print(f"threads {threads} | {seconds:g} s of audio ({len(F)} frames), best of {repeats} | load average {load0:.2f} -> "
          f"{os.getloadavg()[0]:.2f}")
    for name, w, wm, c, ws, cs in (("ours", w_ours, wm_ours, c_ours, ws_ours, cs_ours),
                                   ("plain librosa", w_ref, wm_ref, c_ref, ws_ref, cs_ref)):
        print(f"  {name:14s} {w:6.2f} s wall (median {wm:6.2f}) = {seconds / w:5.1f}x real time | "
              f"{c:6.2f} s CPU = {seconds / c:5.1f}x real time per CPU second | over the {repeats} calls: "
              f"{_mean_ci(seconds / np.array(ws))}x wall, {_mean_ci(seconds / np.array(cs))}x per CPU second")
    print(f"  ratio ours/plain: {w_ref / w_ours:.2f}x wall, {c_ref / c_ours:.2f}x CPU | max |difference| {diff.max():.3g} "
          f"(largest relative to its feature block's range: {rel:.3g}); bit-identical: {bool(diff.max() == 0)}; "
          f"beat column identical: {np.array_equal(F[:, BEAT_COLUMN], R[:, BEAT_COLUMN])}", flush=True)
    return seconds / w_ours, seconds / w_ref, seconds / c_ours, seconds / c_ref, float(diff.max())


def speed(seconds: float, sets, repeats: int = 3):
    """Uncached and cached `music_features` on a wav file, per feature set (this process's thread settings): the first
    full-length call of the process on its own (it also pays one-off costs: fresh memory pages, plans for the new
    sizes), then `repeats` more uncached calls, each with an empty cache directory, as mean +- 95 % interval."""
    audio, _, _ = synth_music(120, seconds, seed=7, genre="rock")
    out = {}
    with tempfile.TemporaryDirectory() as d:
        path = write_wav(Path(d) / "clip.wav", audio)
        music_features(audio[: 5 * SR])  # warm up numba / FFT plans
        for fs in sets:
            walls, cpus = [], []
            for i in range(1 + repeats):
                t0, c0 = time.perf_counter(), time.process_time()
                F = music_features(path, feature_set=fs, cache_dir=Path(d) / f"cache_{fs}_{i}")
                walls.append(time.perf_counter() - t0); cpus.append(time.process_time() - c0)
            t0 = time.perf_counter(); F2 = music_features(path, feature_set=fs, cache_dir=Path(d) / f"cache_{fs}_0")
            t_c = time.perf_counter() - t0
            assert np.array_equal(F, F2)
            rt = seconds / np.array(walls[1:])
            out[fs] = (float(rt.mean()), seconds / t_c, float((seconds / np.array(cpus[1:])).mean()))
            print(f"{fs:9} ({FEATURE_SETS[fs]:3d}-d, {F.shape[0]} frames, from a wav file), uncached: first call {walls[0]:5.2f} s "
                  f"= {seconds / walls[0]:5.1f}x real time; the next {repeats}: {_mean_ci(rt)}x wall, "
                  f"{_mean_ci(seconds / np.array(cpus[1:]))}x per CPU second | cached {t_c * 1000:6.1f} ms = {seconds / t_c:8.0f}x",
                  flush=True)
    return out


_STAGES = ("hpss", "_hpss", "median_filter", "_median_1d", "softmask", "magphase", "_masked_spectra", "istft",
           "chroma_cqt", "estimate_tuning", "_tuning", "__vqt_filter_fft", "melspectrogram", "onset_strength",
           "tempogram", "beat_track", "stft")


def profile(seconds: float):
    "Where the CPU time goes (cProfile with a CPU-time clock, cumulative per function) in ours and in plain librosa."
    import cProfile, pstats
    audio, _, _ = synth_music(120, seconds, seed=7, genre="rock")
    music_features(audio[: 5 * SR]); reference_paper(audio[: 5 * SR])
    cols = {}
    for label, f in (("plain librosa", lambda: reference_paper(audio)), ("ours", lambda: music_features(audio))):
        pr = cProfile.Profile(time.process_time); pr.enable(); f(); pr.disable()
        st = pstats.Stats(pr); tot = {}
        for (_, _, name), (_, _, _, cum, _) in st.stats.items():
            if name in _STAGES: tot[name] = tot.get(name, 0.0) + cum
        tot["TOTAL"] = st.total_tt
        cols[label] = tot
    print(f"CPU seconds by function (cumulative, profiler overhead included), {seconds:g}-s clip:")
    print(f"{'':18s}" + "".join(f"{k:>15s}" for k in cols))
    for k in _STAGES + ("TOTAL",):
        if any(k in c for c in cols.values()):
            print(f"{k:18s}" + "".join(f"{c[k]:15.3f}" if k in c else f"{'-':>15s}" for c in cols.values()))


def _child(threads: int, argv) -> int:
    "Run this script again with every thread pool (BLAS, OpenMP, numba) limited to `threads`, set before numpy loads."
    env = dict(os.environ, OMP_NUM_THREADS=str(threads), MKL_NUM_THREADS=str(threads),
               OPENBLAS_NUM_THREADS=str(threads), NUMBA_NUM_THREADS=str(threads))
    return subprocess.run([sys.executable, __file__, *argv, "--child-threads", str(threads)], env=env).returncode


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="20 clips x 12 s and a 60-s speed clip")
    ap.add_argument("--clips", type=int, default=None)
    ap.add_argument("--seconds", type=float, default=None, help="length of each accuracy clip")
    ap.add_argument("--speed-seconds", type=float, default=None, help="length of the speed clip (180 = 3 min)")
    ap.add_argument("--sets", default="paper", help="comma-separated feature sets to time from a file, or 'all'")
    ap.add_argument("--no-accuracy", action="store_true")
    ap.add_argument("--threads", default="1,2", help="comma-separated thread counts for ours-vs-plain-librosa (each in "
                    "a fresh process with BLAS/OpenMP/numba limited to it, and music_features(workers=...))")
    ap.add_argument("--repeats", type=int, default=3, help="timed calls of each pipeline; the best is reported")
    ap.add_argument("--no-reference", action="store_true", help="skip the ours-vs-plain-librosa comparison")
    ap.add_argument("--profile", action="store_true", help="only print where the CPU time goes, ours and plain librosa")
    ap.add_argument("--child-threads", type=int, default=None, help=argparse.SUPPRESS)
    a = ap.parse_args()
    speed_secs = a.speed_seconds or (60.0 if a.quick else 180.0)
    if a.child_threads is not None:                       # one thread setting, in its own process
        speed_paper(speed_secs, a.child_threads, a.repeats)
        return
    import librosa, scipy
    print("machine:", machine(np, scipy, librosa))
    if a.profile:
        profile(speed_secs)
        return
    clips = a.clips or (20 if a.quick else 40)
    secs = a.seconds or (12.0 if a.quick else 30.0)
    sets = list(FEATURE_SETS) if a.sets == "all" else a.sets.split(",")
    summary = []
    if not a.no_accuracy:
        f, within = accuracy(clips, secs)
        summary.append(f"beat F median {f:.3f} ({clips} clips x {secs:g} s), tempo within 2 % on {within * 100:.0f} %")
    print()
    rt = speed(speed_secs, sets, a.repeats)
    summary += [f"{fs} {u:.1f}x real time uncached (mean of {a.repeats} calls after the first; {cpu:.1f}x per CPU second), "
                f"{c:.0f}x cached ({speed_secs:g}-s clip)"
                for fs, (u, c, cpu) in rt.items()]
    if not a.no_reference:
        print("\nours against the plain librosa pipeline, same clip, same process:")
        for t in (int(x) for x in a.threads.split(",")):
            _child(t, [f"--speed-seconds={speed_secs:g}", f"--repeats={a.repeats}"])
    print("\nSUMMARY: " + "; ".join(summary))


if __name__ == "__main__":
    main()
