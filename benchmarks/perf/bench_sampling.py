#!/usr/bin/env python
"""Benchmark of long-term sampling (longdancediff.sampling) and the `longdancediff dance` command.

Speed: real-time factor (RTF = seconds of dance per wall-clock second) of `generate` at the demo preset with DDIM 50
and 20 steps, and of the whole `longdancediff dance` command (start-up, music features, generation, writing) for a
20 s dance with the default settings (target: under 60 s wall); the paper preset for one chunk, extrapolated to a
20 s dance. Memory: peak RSS of a child process generating a 20 s and a 120 s dance (target: within 10 %).
Quality (needs a trained checkpoint: the bundled demo one or --checkpoint): over 60 s of generation to each of four
synthesized songs (starting at 95, 110, 125, 140 BPM, and changing tempo every 1-3 bars, with held or cut-short
beats, like the toy dataset's pieces; --tempo-spread 0 --tempo-jump 0 for steady songs), freezing rate, Beat Align,
foot sliding, seam jerk and the median interval between kinematic beats (the tempo the body keeps) next to the toy
ground-truth dance to the same song and to a chance level (the truth of another song, scored against this song's beats);
means over the songs (targets: freezing rate at most 5 points above the ground truth's, Beat Align within 10 % of it,
no NaN, root within a 5 m circle). Against the data (the measures of notebook 10's "Motion against its data"): over song-and-seed
pairs (default 4 songs x 2 seeds x 60 s) generated with the model's defaults, as `longdancediff dance` does, the speed
ratio, glitch rate, foot-sliding ratio and freezing share against the toy dataset's dances (default: all splits of one
made like the bundled model's training data, or --data), the seam ratio from a second generation with seam_blend=0
(same songs and seeds), Beat Align over the toy truth's with the beat-column control (the song with another song's
beat columns, as benchmarks/experiments/beat_control.py) and chance beside it, and FID_k of the set against the data; means with
95 % t-intervals over the pairs; --out stores them as JSON with the command, commit, machine and date. Several tempi, none with a beat period that is a multiple of the 20-frame chunk: at
120 BPM (30 frames) every second beat falls on a chunk boundary, and a model whose speed dips at its boundaries scores
well above chance without hearing the music.

Speed and memory do not depend on the weights: without a trained checkpoint an untrained demo-preset model is timed.

    python benchmarks/perf/bench_sampling.py --quick        # 5 s dances, 20 s quality run; about 2-3 minutes here
    python benchmarks/perf/bench_sampling.py                # the figures the issue asks for
    python benchmarks/perf/bench_sampling.py --checkpoint runs/demo/checkpoint.pt
    python benchmarks/perf/bench_sampling.py --data-only --threads 1 --out benchmarks/results/against_data.json
    python benchmarks/perf/bench_sampling.py --data-only --songs 2 --seeds 1 --seconds 2 --toy-n 2 --toy-seconds 2   # seconds
"""
import argparse, json, subprocess, sys, tempfile, time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # benchmarks/: bench_common, the shared helpers
from bench_common import command_line, machine, run_start, store_result
from longdancediff.model import Config, Denoiser
from longdancediff.data import Normalizer
from longdancediff.sampling import DanceModel, generate, load_dance_model
from longdancediff.cli import _threads, _asset, DEMO_CHECKPOINT


def untrained(preset: str, **kw) -> DanceModel:
    "A model with random weights and identity normalizers (speed and memory only)."
    torch.manual_seed(0)
    c = Config.from_preset(preset, **kw)
    return DanceModel(Denoiser(c).eval(), Normalizer(np.zeros(c.motion_dim), np.ones(c.motion_dim)),
                      Normalizer(np.zeros(c.music_dim), np.ones(c.music_dim)))


def save_untrained(path: Path, preset: str) -> Path:
    from longdancediff.checkpoints import save_checkpoint, RunNormalizer
    dm = untrained(preset)
    c = dm.config
    return save_checkpoint(path, {"config": c.to_dict(), "step": 0, "model": dm.model.state_dict(), "ema": None, "mi": None,
                                  "optimizer": None, "normalizer": RunNormalizer(dm.motion_norm, dm.music_norm).state_dict()})


def noise_music(c, seconds: float) -> np.ndarray:
    return np.random.default_rng(0).normal(size=(int(seconds * c.fps), c.music_dim)).astype(np.float32)


def rtf(dm: DanceModel, seconds: float, steps: int) -> tuple[float, float]:
    "(wall seconds, real-time factor) of generate for a dance of `seconds`."
    m = noise_music(dm.config, seconds)
    t0 = time.perf_counter()
    generate(dm, m, steps=steps, seed=0)
    wall = time.perf_counter() - t0
    return wall, seconds / wall


def paper_chunk(n_forward: int) -> tuple[float, float]:
    "(seconds per forward pass, seconds per DDIM-50 chunk) at the paper preset, measured over `n_forward` passes."
    dm = untrained("paper")
    c = dm.config
    mu, pa, fu = torch.randn(1, c.music_len, c.music_dim), torch.randn(1, c.past_len, c.motion_dim), torch.randn(1, c.future_len, c.motion_dim)
    t = torch.tensor([500])
    with torch.inference_mode():
        dm.model(mu, pa, fu, t)                                          # warm-up
        t0 = time.perf_counter()
        for _ in range(n_forward): dm.model(mu, pa, fu, t)
    fwd = (time.perf_counter() - t0) / n_forward
    return fwd, fwd * c.sample_steps


def child_memory(seconds: float, steps: int) -> dict:
    "Run in a child process: RSS before and peak RSS after generating a demo-preset dance of `seconds` (kB)."
    code = (f"import json, sys\n"
            f"sys.path.insert(0, {str(Path(__file__).parent)!r})\n"
            f"from bench_sampling import untrained, noise_music, _threads, rss_kb, reset_peak\n"
            f"from longdancediff.sampling import generate\n"
            f"_threads('auto')\n"
            f"dm = untrained('demo'); m = noise_music(dm.config, {seconds})\n"
            f"generate(dm, m[:dm.config.past_len * 2], steps=1)          # warm-up: allocator, kernels\n"
            f"exact = reset_peak(); before = rss_kb()['VmRSS']\n"
            f"d = generate(dm, m, steps={steps})\n"
            f"r = rss_kb()\n"
            f"print(json.dumps(dict(before=before, peak=r['VmHWM'], exact=exact, frames=len(d),\n"
            f"                      output_kb=(d.poses.nbytes + d.trans.nbytes + d.joints.nbytes) / 1024)))\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=1800)
    if res.returncode: raise RuntimeError(res.stderr)
    return json.loads(res.stdout.strip().splitlines()[-1])


def rss_kb() -> dict:
    "Current (VmRSS) and peak (VmHWM) resident memory of this process, kB (Linux)."
    out = {}
    for line in Path("/proc/self/status").read_text().splitlines():
        k, _, v = line.partition(":")
        if k in ("VmRSS", "VmHWM"): out[k] = int(v.split()[0])
    return out


def reset_peak() -> bool:
    "Reset the kernel's peak-RSS mark to the current RSS (Linux >= 4.0); False where that is not possible."
    try:
        Path("/proc/self/clear_refs").write_text("5"); return True
    except OSError: return False


def cli_wall(ckpt: Path, seconds: float, tmp: Path) -> float:
    "Wall seconds of `longdancediff dance --seconds S` (default settings) on a synthesized song."
    from longdancediff.music import write_wav
    from longdancediff.toy_music import synth_music
    audio, sr, _ = synth_music(120, seconds, seed=11)
    song = write_wav(tmp / "song.wav", audio, sr)
    exe = [sys.executable, "-c", "import sys; from longdancediff.cli import main; sys.exit(main())"]
    t0 = time.perf_counter()
    res = subprocess.run(exe + ["dance", "--checkpoint", str(ckpt), "--music", str(song), "--seconds", f"{seconds:g}",
                                "--out", str(tmp / "dance"), "--quiet"], capture_output=True, text=True, timeout=3600)
    wall = time.perf_counter() - t0
    if res.returncode: raise RuntimeError(res.stderr)
    return wall


QUALITY_BPMS = (95.0, 110.0, 125.0, 140.0)   # beat periods of 37.9, 32.7, 28.8 and 25.7 frames: none a multiple of the chunk


def _metrics(j: np.ndarray, tr: np.ndarray, beats: np.ndarray, chunk: int, offset: int) -> dict:
    from longdancediff.metrics import freezing_rate, beat_align, foot_sliding, boundary_jerk
    from longdancediff.data import kinematic_beats
    finite = bool(np.isfinite(j).all())
    nan = float("nan")
    kb = kinematic_beats(j) if finite else np.array([])
    return dict(finite=finite,
                beat_every=float(np.median(np.diff(kb))) if len(kb) > 1 else nan,
                freezing=freezing_rate(j) if finite else nan,
                beat_align=beat_align(j, beats) if finite else nan,
                foot_sliding=foot_sliding(j) if finite else nan,
                boundary_jerk=boundary_jerk(j, chunk, offset) if finite else nan,
                root_radius=float(np.linalg.norm((tr - tr[0])[:, [0, 2]], axis=1).max()) if finite else nan)


def quality(dm: DanceModel, seconds: float, bpms=QUALITY_BPMS, guidance: float | None = None,
            tempo_spread: float | None = None, tempo_jump: float | None = None) -> dict:
    """Metrics of a generated dance, of the toy ground-truth dance to the same synthesized song, and of the
    ground truth of the next song in `bpms` measured against this song's beats (a dance that ignores this music:
    the chance level), for each tempo in `bpms`; and their means over the tempi."""
    from longdancediff.music import music_features, beat_column
    from longdancediff.toy_music import synth_music
    from longdancediff.toy import toy_dance, frame_loudness, TOY_TEMPO_SPREAD, TOY_TEMPO_JUMP, TOY_SECTION_BARS
    c = dm.config
    spread = TOY_TEMPO_SPREAD if tempo_spread is None else tempo_spread
    jump = TOY_TEMPO_JUMP if tempo_jump is None else tempo_jump
    songs = []
    for i, bpm in enumerate(bpms):
        audio, sr, beat_times = synth_music(bpm, seconds, seed=7 + i, tempo_spread=spread, tempo_jump=jump,
                                            section_bars=TOY_SECTION_BARS)
        feats = music_features(audio, sr, feature_set=c.feature_set)
        n = len(feats)
        gt = toy_dance(beat_times, n, seed=7 + i, loudness=frame_loudness(audio, sr, n))
        songs.append((bpm, feats, gt, np.flatnonzero(feats[:, beat_column(c.feature_set)] > 0.5)))
    out = {"wall": 0.0, "frames": 0, "per_bpm": {}, "tempo_spread": spread, "tempo_jump": jump}
    for i, (bpm, feats, gt, beats) in enumerate(songs):
        t0 = time.perf_counter()
        d = generate(dm, feats, seed=0, guidance=guidance)
        out["wall"] += time.perf_counter() - t0; out["frames"] += len(d)
        other = songs[(i + 1) % len(songs)][2]
        n = min(len(d), len(other.joints))
        ch, off = d.meta["chunk"], d.meta["chunk_offset"]
        out["per_bpm"][bpm] = {"gen": _metrics(d.joints, d.trans, beats, ch, off),
                               "gt": _metrics(gt.joints, gt.trans, beats, ch, off),
                               "chance": _metrics(other.joints[:n], other.trans[:n], beats[beats < n], ch, off)}
    for who in ("gen", "gt", "chance"):
        rows = [r[who] for r in out["per_bpm"].values()]
        out[who] = {k: (all(r[k] for r in rows) if k == "finite" else
                        max(r[k] for r in rows) if k == "root_radius" else float(np.mean([r[k] for r in rows])))
                    for k in rows[0]}
    return out


def speed_and_memory(args, dm, ckpt, trained, speed_s, summary):
    "The speed of `generate` and of the command at the demo preset, one paper-preset chunk, and peak memory."
    c = dm.config
    print(f"\n[speed] {'trained ' + str(ckpt) if trained else 'untrained demo-preset model'}: preset {c.preset}, "
          f"d_model {c.d_model}, {c.n_layers} layers, {c.n_tokens} tokens, chunk {c.future_len} frames, guidance {c.guidance_weight:g}"
          f"{' (two network passes a step)' if c.guidance_weight != 1 else ''}")
    for steps in (50, 20):
        wall, r = rtf(dm, speed_s, steps)
        print(f"  generate, DDIM {steps:2d}: {speed_s:g} s of dance in {wall:6.1f} s wall, RTF {r:5.2f}"
              f"  ({wall / (speed_s * c.fps / c.future_len) * 1000:.0f} ms a chunk)", flush=True)
        summary.append(f"RTF DDIM{steps} {r:.2f}")
    with tempfile.TemporaryDirectory() as tmp:
        ck = ckpt if trained else save_untrained(Path(tmp) / "demo.pt", "demo")
        wall = cli_wall(ck, 20.0, Path(tmp))
        print(f"  longdancediff dance --seconds 20 (defaults: DDIM {c.sample_steps}; start-up + music features + writing "
              f"included): {wall:.1f} s wall, RTF {20 / wall:.2f} (target: under 60 s)", flush=True)
        summary.append(f"dance 20s {wall:.0f}s wall")

    # ---- paper preset, one chunk
    fwd, chunk = paper_chunk(2 if args.quick else 5)
    n_chunks = 20 * 60 // 20
    print(f"\n[paper preset] one forward pass {fwd * 1000:.0f} ms; one DDIM-50 chunk {chunk:.1f} s; "
          f"a 20 s dance ({n_chunks} chunks) extrapolated: {chunk * n_chunks / 60:.1f} min, RTF {20 / (chunk * n_chunks):.3f}", flush=True)
    summary.append(f"paper RTF {20 / (chunk * n_chunks):.3f}")

    # ---- memory
    print("\n[memory] child processes, demo preset, DDIM 2 (memory does not depend on the steps)")
    mem = {}
    for sec in (20.0, 120.0):
        m = child_memory(sec, 2)
        mem[sec] = m
        print(f"  {sec:5.0f} s dance: peak RSS during generation {m['peak'] / 1024:7.1f} MB"
              f"{'' if m['exact'] else ' (process high-water mark: peak could not be reset)'}; before it {m['before'] / 1024:.1f} MB, "
              f"growth {(m['peak'] - m['before']) / 1024:5.1f} MB, of which the output arrays {m['output_kb'] / 1024:.1f} MB", flush=True)
    ratio = mem[120.0]["peak"] / mem[20.0]["peak"] - 1
    print(f"  120 s vs 20 s peak: {ratio * 100:+.1f} % (target within 10 %)")
    summary.append(f"peak RSS 20s {mem[20.0]['peak'] / 1024:.0f}MB 120s {mem[120.0]['peak'] / 1024:.0f}MB ({ratio * 100:+.1f}%)")


# ---------------------------------------------------------------- motion against its data
TOY_DATA = dict(n=64, seconds=30.0, seed=0)   # the bundled model's training data (its model card)


def song_bpms(n: int) -> tuple[float, ...]:
    "`n` starting tempi: QUALITY_BPMS for up to four songs, else evenly from 95 to 140 BPM."
    return QUALITY_BPMS[:n] if n <= len(QUALITY_BPMS) else tuple(float(b) for b in np.round(np.linspace(95, 140, n), 1))


def reference_set(data, split: str, tmp: Path, toy_n: int, toy_seconds: float) -> tuple[list, dict]:
    """The reference dances `(T, 24, 3)` (a toy dataset's split `split`, its ignore list left out) and a description;
    without `data`, a toy dataset made like the bundled model's training data (or smaller: `toy_n`, `toy_seconds`)."""
    from longdancediff.evaluate import list_dances, load_dance
    from longdancediff.toy import make_toy_dataset
    made = data is None
    if made: data = make_toy_dataset(tmp / "toy_data", n=toy_n, seconds=toy_seconds, seed=TOY_DATA["seed"], progress=False)
    files = list_dances(data, split)
    ref = [load_dance(f) for f in files]
    return ref, dict(data=None if made else str(data), made=dict(n=toy_n, seconds=toy_seconds, seed=TOY_DATA["seed"]) if made
                     else None, split=split, n=len(ref), seconds=float(np.mean([len(r) for r in ref])) / 60.0)


def bench_songs(c, n_songs: int, seconds: float, song_seed: int = 7) -> list[dict]:
    """Synthesized songs (as the quality part's): features, beat frames and the toy truth dance to each. Song `i` is
    synthesized with seed `song_seed + i` (another `song_seed`: other songs at the same tempi, e.g. to choose a setting
    on songs the reported figures do not use)."""
    from longdancediff.music import music_features, beat_column
    from longdancediff.toy_music import synth_music
    from longdancediff.toy import toy_dance, frame_loudness, TOY_TEMPO_SPREAD, TOY_TEMPO_JUMP, TOY_SECTION_BARS
    out = []
    for i, bpm in enumerate(song_bpms(n_songs)):
        audio, sr, beat_times = synth_music(bpm, seconds, seed=song_seed + i, tempo_spread=TOY_TEMPO_SPREAD, tempo_jump=TOY_TEMPO_JUMP,
                                            section_bars=TOY_SECTION_BARS)
        f = music_features(audio, sr, feature_set=c.feature_set)
        truth = toy_dance(beat_times, len(f), seed=song_seed + i, loudness=frame_loudness(audio, sr, len(f))).joints
        out.append(dict(bpm=bpm, feats=f, beats=np.flatnonzero(f[:, beat_column(c.feature_set)] > 0.5), truth=truth))
    return out


def beat_columns(feature_set: str) -> np.ndarray | None:
    "The columns the beat-column control swaps (the beat one-hot and, where the set has it, the beat phase)."
    from longdancediff.music import feature_slices
    sl = feature_slices(feature_set)
    return np.r_[tuple(np.arange(sl[k].start, sl[k].stop) for k in ("beat", "beat_phase") if k in sl)]


def _ratio(a, b):
    return None if a is None or b is None or b == 0 else a / b


def _pair(d, blend0, control, song, other, ref_stats) -> dict:
    "The measures of one song-and-seed pair: its dance with the defaults, with seam_blend=0, and its control dance."
    from longdancediff import metrics as M
    j, beats = d.joints, song["beats"]
    ba, ba_truth = M.beat_align(j, beats), M.beat_align(song["truth"][:len(j)], beats)
    fs = M.mean_foot_sliding(j)
    return dict(bpm=song["bpm"], seed=int(d.meta["seed"]), frames=len(j),
                speed_ratio=M.mean_speed(j) / ref_stats["speed"], glitch_rate=M.glitch_rate(j, ref_stats["glitch_threshold"]),
                seam_ratio=M.seam_ratio(blend0.joints, *M.seam_grid(blend0.meta)),
                foot_sliding_ratio=_ratio(fs, ref_stats["foot_sliding"]), freezing=M.freezing_rate(j),
                beat_align=ba, beat_align_truth=ba_truth, beat_align_ratio=_ratio(ba, ba_truth),
                beat_control_ratio=None if control is None else _ratio(M.beat_align(control.joints, beats), ba_truth),
                beat_chance_ratio=None if other is None else _ratio(M.beat_align(other["truth"][:len(j)], beats), ba_truth),
                speed=M.mean_speed(j), foot_sliding=fs)


PAIR_KEYS = {  # measure: how it is printed (label, unit, scale)
    "speed_ratio": ("speed ratio", "", 1), "glitch_rate": ("glitch rate", "%", 100),
    "seam_ratio": ("seam ratio (seam_blend=0)", "", 1), "foot_sliding_ratio": ("foot-sliding ratio", "", 1),
    "freezing": ("freezing share", "%", 100), "beat_align_ratio": ("Beat Align / truth's", "", 1),
    "beat_control_ratio": ("  beat-column control", "", 1), "beat_chance_ratio": ("  chance (another song's truth)", "", 1)}


def _truth_row(song, ref_stats) -> dict:
    "The same measures for the toy truth dance to a song (a yardstick: the data's own generator)."
    from longdancediff import metrics as M
    t = song["truth"]
    return dict(bpm=song["bpm"], speed_ratio=M.mean_speed(t) / ref_stats["speed"],
                glitch_rate=M.glitch_rate(t, ref_stats["glitch_threshold"]),
                foot_sliding_ratio=_ratio(M.mean_foot_sliding(t), ref_stats["foot_sliding"]), freezing=M.freezing_rate(t))


def against_data(dm: DanceModel, songs: list, seeds: int, ref: list, beat_control: bool = True,
                 guidance: float | None = None) -> dict:
    """Every song-and-seed pair generated with the model's defaults (what `longdancediff dance` uses; `guidance`
    replaces the model's guidance weight), again with
    seam_blend=0 (for the seam ratio) and, with `beat_control` and several songs, with another song's beat columns;
    each pair measured against the reference dances `ref`. Returns pairs, truth rows, summary (mean, half-width, n) and FID_k."""
    from longdancediff import metrics as M
    from longdancediff.evaluate import mean_interval
    stats = dict(speed=M.mean_speed(ref), glitch_threshold=M.glitch_threshold(ref), foot_sliding=M.mean_foot_sliding(ref))
    stats.update(glitch_rate=M.glitch_rate(ref, stats["glitch_threshold"]),
                 freezing=float(np.mean([M.freezing_rate(r) for r in ref])))
    feats = [s["feats"] for s in songs for _ in range(seeds)]
    sd = [k for _ in songs for k in range(seeds)]
    t0 = time.perf_counter()
    dances = generate(dm, feats, seed=sd, guidance=guidance)
    blend0 = generate(dm, feats, seed=sd, seam_blend=0, guidance=guidance)
    control = None
    if beat_control and len(songs) > 1:
        cols, swapped = beat_columns(dm.config.feature_set), []
        for i, s in enumerate(songs):
            f, g = s["feats"].copy(), songs[(i + 1) % len(songs)]["feats"]
            m = min(len(f), len(g)); f[:m, cols] = g[:m, cols]
            swapped += [f] * seeds
        control = generate(dm, swapped, seed=sd, guidance=guidance)
    wall = time.perf_counter() - t0
    pairs = [_pair(d, blend0[k], None if control is None else control[k], songs[k // seeds],
                   songs[(k // seeds + 1) % len(songs)] if len(songs) > 1 else None, stats) for k, d in enumerate(dances)]
    truth = [_truth_row(s, stats) for s in songs]
    summary = {k: mean_interval([p[k] for p in pairs]) + (sum(p[k] is not None for p in pairs),) for k in PAIR_KEYS}
    truth_summary = {k: mean_interval([t[k] for t in truth]) + (len(truth),) for k in truth[0] if k != "bpm"}
    return dict(reference_stats=stats, pairs=pairs, truth=truth, summary=summary, truth_summary=truth_summary,
                FID_k=M.fid_k([d.joints for d in dances], ref) if len(dances) > 1 else None,
                truth_FID_k=M.fid_k([s["truth"] for s in songs], ref) if len(songs) > 1 else None,
                wall=wall, frames=int(sum(len(d) for d in dances)),
                meta=dict({k: v for k, v in dances[0].meta.items() if k != "seed"}, guidance_used=dm.config.guidance_weight
                          if dances[0].meta["guidance"] is None else dances[0].meta["guidance"]))


def _ci(m, h, unit="", scale=1) -> str:
    if m is None or not np.isfinite(m): return "-"
    return f"{m * scale:.3g}{unit}" + ("" if not np.isfinite(h) else f" ± {h * scale:.2g}{unit}")


def print_against(r: dict, songs: list, seeds: int, ref_info: dict):
    "The table of `against_data`'s result."
    s, st, meta = r["summary"], r["reference_stats"], r["meta"]
    where = (f"the toy dataset {ref_info['data']}" if ref_info["data"] else
             "a toy dataset made like the bundled model's training data ("
             + ", ".join(f"{k} {v:g}" for k, v in ref_info["made"].items()) + ")")
    bpms = ", ".join(f"{x['bpm']:g}" for x in songs)
    fs = "-" if st["foot_sliding"] is None else f"{st['foot_sliding']:.2f}"
    print(f"\n[against the data] {len(r['pairs'])} song-and-seed pairs: {len(songs)} synthesized songs at "
          f"{bpms} BPM x seeds 0-{seeds - 1}, {r['frames'] / len(r['pairs']) / 60:.0f} s each; "
          f"the dance command's defaults ({meta['sampler'].upper()} {meta['steps']}, guidance {meta['guidance_used']:g}, "
          f"seam blend {meta['seam_blend']} frames); generated in {r['wall']:.0f} s")
    print(f"  reference: {ref_info['n']} dances of {where}, split {ref_info['split']}, {ref_info['seconds']:.0f} s each: "
          f"mean joint speed {st['speed']:.3f} m/s, glitch threshold {st['glitch_threshold']:.2f} m/s (its 99.9th-percentile "
          f"frame peak; its own glitch rate {100 * st['glitch_rate']:.2f}%), foot sliding "
          f"{fs} mm/frame, freezing {100 * st['freezing']:.1f}%")
    print("  means with 95 % t-intervals over the pairs (evaluate.mean_interval); 'toy truth': the toy dance to each song")
    print(f"  {'':34s} {'generated':>20s} {'toy truth':>18s}")
    for k, (label, unit, scale) in PAIR_KEYS.items():
        m, h, n = s[k]
        t = r["truth_summary"].get(k)
        print(f"  {label:34s} {_ci(m, h, unit, scale):>20s} {'' if t is None else _ci(t[0], t[1], unit, scale):>18s}")
    fk = lambda v: "-" if v is None else f"{v:.2f}"
    print(f"  {'FID_k vs the data':34s} {fk(r['FID_k']):>20s} {fk(r['truth_FID_k']):>18s}   (one set each)")
    print("  speed, glitch, foot-sliding ratios: metrics.motion_against_data's definitions, each pair against the reference "
          "set; seam ratio: body speed into each chunk's first frame over the chunk's other frames, from a second generation "
          "with seam_blend=0 (same songs and seeds); Beat Align / truth's: against the toy truth to the same song; the "
          "beat-column control gets another song's beat columns, the chance row is another song's truth.")


def _positive(kind):
    def conv(s):
        v = kind(s)
        if not v > 0 or v != v: raise argparse.ArgumentTypeError(f"{s!r}: must be a number above 0")
        return v
    conv.__name__ = kind.__name__
    return conv


def write_result(path: Path, args, argv, ref_info, songs, r, extra: dict):
    "The JSON record: the command, the commit, machine and date as the run began (`extra`), the settings, every number."
    from longdancediff.evaluate import _clean
    out = dict(command=command_line(argv, __file__), code=extra["code"], machine=extra["machine"],
               date=extra["date"],
               settings=dict(checkpoint=str(extra["checkpoint"]), songs=[x["bpm"] for x in songs], seeds=args.seeds,
                             seconds=args.seconds, threads=args.threads, beat_control=not args.no_beat_control,
                             generation=r["meta"]),
               reference=ref_info, results={k: v for k, v in r.items() if k != "meta"}, summary_lines=extra["summary"])
    store_result(path, _clean(out), extra["run"], argv, __file__)
    print("wrote", path)


def main(argv=None):
    argv = sys.argv[1:] if argv is None else list(argv)
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="short dances (5 s speed runs, 20 s quality and data runs)")
    ap.add_argument("--checkpoint", help="trained checkpoint for the quality part (default: the bundled demo checkpoint)")
    ap.add_argument("--no-quality", action="store_true", help="skip the quality part")
    ap.add_argument("--quality-only", action="store_true", help="skip the speed, paper-preset and memory parts")
    ap.add_argument("--guidance", type=float, help="classifier-free guidance weight for the quality part (default: the model's)")
    ap.add_argument("--tempo-spread", type=float, help="tempo changes of the quality songs (default: the toy dataset's 0.15)")
    ap.add_argument("--tempo-jump", type=float, help="held or cut-short beats of the quality songs (default: the toy dataset's 0.5)")
    ap.add_argument("--data-only", action="store_true", help="only the part against the data")
    ap.add_argument("--no-data", action="store_true", help="skip the part against the data")
    ap.add_argument("--songs", type=_positive(int), default=4, help="synthesized songs for the part against the data (default 4)")
    ap.add_argument("--seeds", type=_positive(int), default=2, help="seeds per song (default 2: 8 song-and-seed pairs)")
    ap.add_argument("--seconds", type=_positive(float), help="seconds of dance per pair (default 60; 20 with --quick)")
    ap.add_argument("--data", help="toy dataset (AIST++ layout) whose dances are the reference; default: one made like "
                                   "the bundled model's training data (make_toy_dataset n=64, seconds=30, seed=0)")
    ap.add_argument("--split", default="all", help="split(s) of the reference dataset (default all: every sequence "
                                                   "less the ignore list)")
    ap.add_argument("--toy-n", type=_positive(int), help="dances of the made toy dataset (default 64; 16 with --quick)")
    ap.add_argument("--toy-seconds", type=_positive(float), help="seconds of each (default 30; 10 with --quick)")
    ap.add_argument("--no-beat-control", action="store_true", help="skip the beat-column control generation")
    ap.add_argument("--threads", default="auto", help="torch threads: a number, or auto (what `longdancediff dance` does)")
    ap.add_argument("--out", help="write the part against the data (command, commit, machine, date, results) as JSON here")
    args = ap.parse_args(argv)
    if args.threads != "auto":
        try: args.threads = int(args.threads); assert args.threads > 0
        except (ValueError, AssertionError): ap.error(f"--threads {args.threads!r}: a positive integer or auto")
    if args.data_only and args.no_data: ap.error("--data-only and --no-data exclude each other")
    if args.out and args.no_data: ap.error("--out stores the part against the data, which --no-data skips")
    _threads(args.threads)
    print("machine:", machine(), flush=True)
    speed_s, q_s = (5.0, 20.0) if args.quick else (20.0, 60.0)
    ckpt = Path(args.checkpoint) if args.checkpoint else _asset(DEMO_CHECKPOINT)
    trained = ckpt.is_file()
    summary = []

    dm = load_dance_model(ckpt) if trained else untrained("demo")
    c = dm.config
    if not (args.quality_only or args.data_only): speed_and_memory(args, dm, ckpt, trained, speed_s, summary)

    # ---- quality
    if args.no_quality or args.data_only: summary.append("quality skipped")
    elif not trained:
        print(f"\n[quality] skipped: no trained checkpoint ({ckpt} is missing; pass --checkpoint)")
        summary.append("quality skipped (no checkpoint)")
    else:
        q = quality(dm, q_s, guidance=args.guidance, tempo_spread=args.tempo_spread,
                    tempo_jump=args.tempo_jump)
        g, t, ch = q["gen"], q["gt"], q["chance"]
        w = c.guidance_weight if args.guidance is None else args.guidance
        print(f"\n[quality] {q_s:g} s to each of {len(q['per_bpm'])} synthesized songs at "
              f"{', '.join(f'{b:g}' for b in q['per_bpm'])} BPM, tempo spread {q['tempo_spread']:g}, jump {q['tempo_jump']:g} ({q['frames']} frames in all, generated in {q['wall']:.0f} s; "
              f"{c.sampler.upper()} {c.sample_steps}, guidance {w:g})")
        print("  Beat Align per tempo:  " + "   ".join(f"{b:g} BPM: {r['gen']['beat_align']:.3f} (truth {r['gt']['beat_align']:.3f}, "
                                                      f"chance {r['chance']['beat_align']:.3f})" for b, r in q["per_bpm"].items()))
        print("  kinematic beat every (median frames):  " + "   ".join(
            f"{b:g} BPM: {r['gen']['beat_every']:.1f} (truth {r['gt']['beat_every']:.1f})" for b, r in q["per_bpm"].items()))
        print(f"  means over the tempi:")
        print(f"  {'':22s} {'freezing':>9s} {'BeatAlign':>9s} {'slide mm/f':>10s} {'root radius m':>13s} {'seam jerk':>9s} {'finite':>6s}")
        for name, r in (("generated", g), ("toy truth", t), ("chance (other song)", ch)):
            print(f"  {name:22s} {r['freezing'] * 100:8.1f}% {r['beat_align']:9.3f} {r['foot_sliding']:10.2f} {r['root_radius']:13.2f} "
                  f"{r['boundary_jerk']:9.2f} {str(r['finite']):>6s}")
        print("  chance: the toy truth of the next song, scored against this song's beats (a dance that ignores the music).")
        print("  seam jerk: metrics.boundary_jerk, mean jerk at the chunk boundaries over mean jerk inside the chunks "
              "(1 = seamless; the truth is measured on the same grid). root radius: the largest over the songs.")
        checks = {"freezing <= gt + 5 pts": g["freezing"] <= t["freezing"] + 0.05,
                  "beat align within 10 %": abs(g["beat_align"] / t["beat_align"] - 1) <= 0.10,
                  "no NaN": g["finite"], "root within 5 m": g["root_radius"] <= 5.0}
        for k, ok in checks.items(): print(f"  {'PASS' if ok else 'FAIL'}  {k}")
        summary.append(f"quality {sum(checks.values())}/{len(checks)} pass (freeze {g['freezing'] * 100:.1f}% vs {t['freezing'] * 100:.1f}%, "
                       f"BA {g['beat_align']:.3f} vs {t['beat_align']:.3f}, chance {ch['beat_align']:.3f}; seam jerk {g['boundary_jerk']:.2f})")

    if not args.no_data: data_part(args, argv, dm, ckpt, trained, summary)
    print("\nbench_sampling: " + "; ".join(summary))


def data_part(args, argv, dm, ckpt, trained, summary):
    "Motion against its data: the measures of notebook 10 over song-and-seed pairs, printed, and stored with --out."
    if not trained:
        print(f"\n[against the data] skipped: no trained checkpoint ({ckpt} is missing; pass --checkpoint)")
        summary.append("against the data skipped (no checkpoint)"); return
    from datetime import datetime, timezone
    from ablation import code_version
    start = dict(code=code_version(), machine=machine(), date=datetime.now(timezone.utc).isoformat(timespec="seconds"),
                 run=run_start())
    quick = args.quick                                         # the record names the code and machine as the run began
    seconds = args.seconds or (20.0 if quick else 60.0)
    toy_n, toy_s = args.toy_n or (16 if quick else TOY_DATA["n"]), args.toy_seconds or (10.0 if quick else TOY_DATA["seconds"])
    with tempfile.TemporaryDirectory() as tmp:
        ref, ref_info = reference_set(args.data, args.split, Path(tmp), toy_n, toy_s)
    songs = bench_songs(dm.config, args.songs, seconds)
    args.seconds = seconds
    r = against_data(dm, songs, args.seeds, ref, beat_control=not args.no_beat_control)
    print_against(r, songs, args.seeds, ref_info)
    s, fk = r["summary"], "-" if r["FID_k"] is None else f"{r['FID_k']:.1f}"
    line = (f"against the data ({len(r['pairs'])} pairs x {seconds:g} s): speed ratio {_ci(*s['speed_ratio'][:2])}, "
            f"glitch {_ci(*s['glitch_rate'][:2], '%', 100)}, seam ratio {_ci(*s['seam_ratio'][:2])}, "
            f"foot sliding ratio {_ci(*s['foot_sliding_ratio'][:2])}, freezing {_ci(*s['freezing'][:2], '%', 100)}, "
            f"BA/truth {_ci(*s['beat_align_ratio'][:2])} (beat-column control {_ci(*s['beat_control_ratio'][:2])}), "
            f"FID_k {fk}")
    summary.append(line)
    if args.out: write_result(Path(args.out), args, argv, ref_info, songs, r, dict(start, checkpoint=ckpt, summary=[line]))


if __name__ == "__main__":
    main()
