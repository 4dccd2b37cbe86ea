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
no NaN, root within a 5 m circle). Several tempi, none with a beat period that is a multiple of the 20-frame chunk: at
120 BPM (30 frames) every second beat falls on a chunk boundary, and a model whose speed dips at its boundaries scores
well above chance without hearing the music.

Speed and memory do not depend on the weights: without a trained checkpoint an untrained demo-preset model is timed.

    python benchmarks/bench_sampling.py --quick        # 5 s dances, 20 s quality run; about 2-3 minutes here
    python benchmarks/bench_sampling.py                # the figures the issue asks for
    python benchmarks/bench_sampling.py --checkpoint runs/demo/checkpoint.pt
"""
import argparse, json, subprocess, sys, tempfile, time
from pathlib import Path

import numpy as np
import torch

from bench_common import machine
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


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="short dances (5 s speed runs, 20 s quality run)")
    ap.add_argument("--checkpoint", help="trained checkpoint for the quality part (default: the bundled demo checkpoint)")
    ap.add_argument("--no-quality", action="store_true", help="skip the quality part")
    ap.add_argument("--quality-only", action="store_true", help="skip the speed, paper-preset and memory parts")
    ap.add_argument("--guidance", type=float, help="classifier-free guidance weight for the quality part (default: the model's)")
    ap.add_argument("--tempo-spread", type=float, help="tempo changes of the quality songs (default: the toy dataset's 0.15)")
    ap.add_argument("--tempo-jump", type=float, help="held or cut-short beats of the quality songs (default: the toy dataset's 0.5)")
    args = ap.parse_args()
    _threads("auto")                                                     # what `longdancediff dance` does
    print("machine:", machine(), flush=True)
    speed_s, q_s = (5.0, 20.0) if args.quick else (20.0, 60.0)
    ckpt = Path(args.checkpoint) if args.checkpoint else _asset(DEMO_CHECKPOINT)
    trained = ckpt.is_file()
    summary = []

    dm = load_dance_model(ckpt) if trained else untrained("demo")
    c = dm.config
    if not args.quality_only: speed_and_memory(args, dm, ckpt, trained, speed_s, summary)

    # ---- quality
    if args.no_quality: summary.append("quality skipped")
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

    print("\nbench_sampling: " + "; ".join(summary))


if __name__ == "__main__":
    main()
