#!/usr/bin/env python
"""Sampling speed of LongDanceDiff against EDGE, in one process, and of the `longdancediff dance` command.

Sections (each prints its figures and says what is measured and what is extrapolated):
  [forward]  one paper-preset denoiser forward pass (batch 1, 380 tokens): plain fp32, and each lever alone and together:
             `reuse` (music and past embedded once a chunk, the last block computing the 20 future tokens only; exact)
             and bf16 autocast; guidance as two forward passes against one batch of two.
  [dance]    a 20 s paper-preset dance (60 chunks of 20 frames, 50 DDIM steps each): `--chunks` chunks timed with
             `DanceSampler` per setting, the whole dance extrapolated (chunks are sequential and all cost the same).
  [edge]     with --edge PATH (an EDGE checkout): its DanceDecoder as EDGE.py builds it (512 wide, 8 layers, 8 heads,
             5 s windows of 150 frames at 30 fps, 4800 Jukebox features), for the same 20 s dance: 7 half-overlapping
             windows in one batch, guidance as its two forward passes, 50 DDIM steps; `--edge-steps` steps timed,
             50 extrapolated. Then the ratio ours / EDGE. Without --edge this section is skipped.
  [cli]      wall time of `longdancediff dance --seconds 20` (bundled demo model and track; a fresh process each,
             start-up, music features and writing included) with the defaults and with the options given.
  [quality]  with --quality: the bundled demo model's 20 s dances to synthesized songs, `--seeds` runs (seed i and
             a song at its own tempo), freezing rate, Beat Align and foot sliding per setting (fp32 and bf16 at the
             model's 20 steps, fp32 at 50 and 10 steps): mean and 95 % interval (t distribution over the runs), and the
             change against the default.

    python benchmarks/bench_speed.py --edge /tmp/edge              # speed; about 3 minutes here
    python benchmarks/bench_speed.py --no-cli --quality --seeds 4  # quality of the levers (demo model)
"""
import argparse, os, platform, statistics, subprocess, sys, tempfile, time
from pathlib import Path

import numpy as np
import torch

from longdancediff.model import Config, Denoiser, example_inputs
from longdancediff.data import Normalizer
from longdancediff.sampling import (DanceModel, DanceSampler, idle_motion, precision_context, bf16_weights,
                                    load_dance_model, generate)

DANCE_SECONDS = 20.0


def machine() -> str:
    cpu = platform.processor() or "?"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"): cpu = line.split(":", 1)[1].strip(); break
    except OSError: pass
    return (f"{cpu}; {os.cpu_count()} logical CPUs; torch {torch.__version__}; {torch.get_num_threads()} torch thread(s); "
            f"load average {os.getloadavg()[0]:.1f}")


def timed(f, n: int, warmup: int = 1) -> float:
    "Median seconds of `n` calls of `f` after `warmup` calls."
    with torch.inference_mode():
        for _ in range(warmup): f()
        ts = []
        for _ in range(n):
            t0 = time.perf_counter(); f(); ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def untrained(preset: str, **kw) -> DanceModel:
    torch.manual_seed(0)
    c = Config.preset(preset, **kw)
    return DanceModel(Denoiser(c).eval(), Normalizer(np.zeros(c.motion_dim), np.ones(c.motion_dim)),
                      Normalizer(np.zeros(c.music_dim), np.ones(c.music_dim)))


def best(f, n: int) -> float:
    "Least seconds of `n` calls of `f` after one warm-up call (the least disturbed by other work on a shared machine)."
    with torch.inference_mode():
        f()
        ts = []
        for _ in range(n):
            t0 = time.perf_counter(); f(); ts.append(time.perf_counter() - t0)
    return min(ts)


def math_attention(f):
    "Run `f` with attention forced onto torch's unfused reference ('math') backend: what the fused kernel saves."
    from torch.nn.attention import sdpa_kernel, SDPBackend
    with sdpa_kernel(SDPBackend.MATH): return f()


def forward_rows(n: int, rounds: int) -> dict:
    "Seconds per paper-preset forward pass (batch 1) per setting: best of `n` passes, the settings interleaved `rounds` times."
    m = untrained("paper", cond_drop_prob=0.1).model             # music dropout only so that guidance can be timed
    fast = bf16_weights(m)
    mu, pa, fu, t = example_inputs(m.config, 1)
    one, zero = torch.ones(1, dtype=torch.bool), torch.zeros(1, dtype=torch.bool)
    with torch.inference_mode():
        with precision_context("cpu", "bf16"): nb, nbf = m.conditioned(mu, pa, 1.0), fast.conditioned(mu, pa, 1.0)
        settings = {"fp32 plain forward": ("fp32", lambda: m(mu, pa, fu, t)),
                    "fp32 reuse": ("fp32", (lambda f: lambda: f(fu, t))(m.conditioned(mu, pa, 1.0))),
                    "bf16 autocast, plain forward": ("bf16", lambda: m(mu, pa, fu, t)),
                    "bf16 autocast, reuse": ("bf16", lambda: nb(fu, t)),
                    "bf16 weights cast once, reuse": ("bf16", lambda: nbf(fu, t)),
                    "fp32 plain, attention on the math backend": ("fp32", lambda: math_attention(lambda: m(mu, pa, fu, t))),
                    "fp32 guidance as two forwards": ("fp32", lambda: (m(mu, pa, fu, t, music_mask=one), m(mu, pa, fu, t, music_mask=zero))),
                    "fp32 guidance, one batch of two": ("fp32", lambda: m.guided(mu, pa, fu, t, 2.0))}
    rows = {k: [] for k in settings}
    for _ in range(rounds):
        for k, (prec, f) in settings.items():
            with precision_context("cpu", prec): rows[k].append(best(f, n))
    return {k: min(v) for k, v in rows.items()}


def chunk_seconds(dm: DanceModel, steps: int, precision: str, reuse: bool) -> float:
    "Wall seconds of one `DanceSampler` chunk (music window, `steps` DDIM steps, decoding), after one warm-up chunk."
    c = dm.config
    music = np.random.default_rng(0).normal(size=(int(DANCE_SECONDS * c.fps), c.music_dim)).astype(np.float32)
    s = DanceSampler(dm.model, dm.motion_norm, dm.music_norm, [music], [len(music)], [0], [idle_motion(c.past_len)],
                     steps=steps, precision=precision, reuse=reuse)
    s.step()
    t0 = time.perf_counter(); s.step()
    return time.perf_counter() - t0


def edge_net(path: Path):
    "EDGE's DanceDecoder as EDGE.py builds it, and inputs for its 7 windows of a 20 s dance."
    sys.path.insert(0, str(path))
    from model.model import DanceDecoder                  # EDGE's own module, from its checkout
    torch.manual_seed(0)
    repr_dim, horizon, feature_dim = 3 + 24 * 6 + 4, 150, 4800     # as EDGE.py sets them (30 fps, 5 s, Jukebox)
    net = DanceDecoder(nfeats=repr_dim, seq_len=horizon, latent_dim=512, ff_size=1024, num_layers=8, num_heads=8,
                       dropout=0.1, cond_feature_dim=feature_dim).eval()
    B = 7                                                  # 5 s windows every 2.5 s over 20 s
    return net, (torch.randn(B, horizon, repr_dim), torch.randn(B, horizon, feature_dim), torch.full((B,), 500))


def head_to_head(edge_path, rounds: int, edge_bf16: bool = False) -> None:
    "Our 20 s paper-preset dance per setting and EDGE's, measured interleaved in `rounds` rounds (least of the rounds)."
    n_chunks = int(DANCE_SECONDS * 60 // 20)
    dm = untrained("paper")
    ours = {(p, r): [] for p, r in (("fp32", False), ("fp32", True), ("bf16", True))}
    edge = {"fp32": [], "bf16": []} if edge_bf16 else {"fp32": []}
    if edge_path is not None:
        net, (x, cond, t) = edge_net(edge_path)
        nets = {"fp32": net, "bf16": net}                    # EDGE's attention keeps its own weights: plain autocast
    for _ in range(rounds):
        for (p, r), v in ours.items():
            c2, c10 = chunk_seconds(dm, 2, p, r), chunk_seconds(dm, 10, p, r)
            step = (c10 - c2) / 8
            v.append((step, max(0.0, c2 - 2 * step)))
        if edge_path is not None:
            for p in edge:
                with precision_context("cpu", p): edge[p].append(best(lambda: nets[p].guided_forward(x, cond, t, 2.0), 1))
    print(f"\n[dance] paper preset (untrained weights: speed only), a {DANCE_SECONDS:g} s dance = {n_chunks} chunks. Per setting, "
          f"one chunk at 2 and at 10 DDIM steps gives the cost of a step and of the rest of a chunk; the dance is EXTRAPOLATED "
          f"as {n_chunks} x (rest + steps x step). Least of {rounds} interleaved rounds.")
    rows = {}
    for (p, r), v in ours.items():
        step, fixed = min(s for s, _ in v), min(f for _, f in v)
        for steps in (50, 20, 10):
            if (p, r) != ("bf16", True) and steps != 50: continue
            rows[f"{p}, {'reuse' if r else 'plain'}, DDIM {steps}"] = n_chunks * (fixed + steps * step)
        rest = f"{fixed * 1e3:5.1f} ms" if fixed > 0 else "below the timing noise"
        print(f"  {p}, {'reuse' if r else 'plain'}: {step * 1e3:6.1f} ms a step; the rest of a chunk (music window, decoding): {rest}", flush=True)
    for k, v in rows.items(): print(f"  {k:24s} {v:7.1f} s for the dance")
    if edge_path is None:
        print("\n[edge] skipped: pass --edge PATH (a Stanford-TML/EDGE checkout) to time EDGE's DanceDecoder in this process")
        return
    print(f"\n[edge] EDGE DanceDecoder from {edge_path} as EDGE.py builds it: 7 windows of 150 frames in one batch, guidance = "
          f"two forward passes; one step timed per round (interleaved with ours), 50 steps EXTRAPOLATED")
    e = {p: 50 * min(v) for p, v in edge.items()}
    for p in edge: print(f"  EDGE {p}: {min(edge[p]):5.2f} s a step -> {e[p]:6.1f} s for the dance")
    print("  ratio ours / EDGE (same process, same threads):")
    for k, v in rows.items():
        print(f"    ours {k:24s} / EDGE fp32 {v / e['fp32']:5.2f}" + (f"    / EDGE bf16 {v / e['bf16']:5.2f}" if "bf16" in e else ""))


def cli_wall(extra: list[str], tmp: Path) -> float:
    exe = [sys.executable, "-c", "import sys; from longdancediff.cli import main; sys.exit(main())"]
    t0 = time.perf_counter()
    r = subprocess.run(exe + ["dance", "--seconds", f"{DANCE_SECONDS:g}", "--out", str(tmp / "d"), "--overwrite",
                              "--quiet", *extra], capture_output=True, text=True, timeout=600)
    wall = time.perf_counter() - t0
    if r.returncode: raise RuntimeError(r.stderr)
    return wall


def startup() -> None:
    "What the `dance` command's start-up spends its time on: `python -X importtime` of its modules, in a fresh process."
    code = "import longdancediff.cli, longdancediff.sampling, longdancediff.train"
    r = subprocess.run([sys.executable, "-X", "importtime", "-c", code], capture_output=True, text=True, timeout=300)
    cum = {}
    for line in r.stderr.splitlines():
        parts = line.split("|")
        if len(parts) == 3 and parts[1].strip().isdigit(): cum[parts[2].strip()] = int(parts[1]) / 1e6
    print("  cumulative import seconds (a module counts what it imports first; later importers reuse it):")
    for mod in ("torch", "scipy.signal", "numba", "librosa", "librosa.core.pitch", "longdancediff.music", "longdancediff.data",
                "longdancediff.sampling", "matplotlib.pyplot", "longdancediff.train", "longdancediff.cli"):
        if mod in cum: print(f"    {mod:24s} {cum[mod]:5.2f} s")
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-c", "import librosa, numpy; import librosa.beat"], capture_output=True, timeout=300)
    t1 = time.perf_counter()
    r = subprocess.run([sys.executable, "-c", "import librosa, numpy"], capture_output=True, timeout=300)
    t2 = time.perf_counter()
    print(f"  librosa.beat on first use (its numba kernels compiled): {(t1 - t0) - (t2 - t1):.2f} s beyond importing librosa")


def interval(xs) -> tuple[float, float]:
    "Mean and half-width of the 95 % t interval."
    from scipy import stats
    xs = np.asarray(xs, float)
    if len(xs) < 2: return float(xs.mean()), float("nan")
    return float(xs.mean()), float(stats.t.ppf(0.975, len(xs) - 1) * xs.std(ddof=1) / np.sqrt(len(xs)))


def quality(seeds: int):
    from longdancediff.music import music_features, beat_column
    from longdancediff.toy_music import synth_music
    from longdancediff.metrics import freezing_rate, beat_align, foot_sliding
    from longdancediff.cli import _asset, DEMO_CHECKPOINT
    dm = load_dance_model(_asset(DEMO_CHECKPOINT))
    c = dm.config
    settings = {f"fp32, {c.sample_steps} steps (default)": dict(precision="fp32", steps=c.sample_steps),
                f"bf16, {c.sample_steps} steps": dict(precision="bf16", steps=c.sample_steps),
                "fp32, 50 steps": dict(precision="fp32", steps=50), "fp32, 10 steps": dict(precision="fp32", steps=10)}
    res = {k: {"freezing": [], "beat_align": [], "foot_sliding": [], "wall": []} for k in settings}
    for i in range(seeds):
        bpm = 95.0 + 15.0 * i
        audio, sr, _ = synth_music(bpm, DANCE_SECONDS + 2, seed=7 + i)
        feats = music_features(audio, sr, feature_set=c.feature_set)
        beats = np.flatnonzero(feats[:, beat_column(c.feature_set)] > 0.5)
        for k, kw in settings.items():
            t0 = time.perf_counter()
            d = generate(dm, feats, seconds=DANCE_SECONDS, seed=i, **kw)
            res[k]["wall"].append(time.perf_counter() - t0)
            res[k]["freezing"].append(freezing_rate(d.joints)); res[k]["beat_align"].append(beat_align(d.joints, beats[beats < len(d)]))
            res[k]["foot_sliding"].append(foot_sliding(d.joints))
        print(f"  run {i}: seed {i}, song at {bpm:g} BPM done", flush=True)
    base = next(iter(settings))
    print(f"  {'setting':24s} {'freezing %':>18s} {'Beat Align':>18s} {'foot sliding':>18s} {'wall s':>8s}")
    for k, r in res.items():
        cells = []
        for m, scale in (("freezing", 100), ("beat_align", 1), ("foot_sliding", 1)):
            mu, hw = interval(np.array(r[m]) * scale)
            cells.append(f"{mu:8.3f} ± {hw:7.3f}")
        print(f"  {k:24s} {cells[0]:>18s} {cells[1]:>18s} {cells[2]:>18s} {np.mean(r['wall']):8.1f}")
    print(f"  change of the mean against '{base}' (paired differences over the runs: mean ± 95 % half-width):")
    for k, r in res.items():
        if k == base: continue
        parts = []
        for m in ("freezing", "beat_align", "foot_sliding"):
            b = np.mean(res[base][m])
            mu, hw = interval(np.array(r[m]) - np.array(res[base][m]))
            parts.append(f"{m} {mu / b * 100 if b else float('nan'):+6.1f} % (± {hw / b * 100 if b else float('nan'):.1f})")
        print(f"    {k:24s} " + "; ".join(parts))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--edge", type=Path, help="an EDGE checkout (Stanford-TML/EDGE): time its DanceDecoder too")
    ap.add_argument("--edge-bf16", action="store_true", help="also time EDGE under bf16 autocast (slow on CPU: see the notes)")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    ap.add_argument("--repeats", type=int, default=3, help="timed forward passes per setting and round (the least is kept)")
    ap.add_argument("--rounds", type=int, default=3, help="interleaved rounds of the timings (the least is reported)")
    ap.add_argument("--no-cli", action="store_true", help="skip the `longdancediff dance` timings")
    ap.add_argument("--cli-options", nargs="*", default=["--precision bf16", "--steps 10"],
                    help="option sets for the `dance` timings besides the defaults")
    ap.add_argument("--no-speed", action="store_true", help="skip the forward, dance and EDGE timings")
    ap.add_argument("--quality", action="store_true", help="the toy metrics of each lever (demo model)")
    ap.add_argument("--seeds", type=int, default=4, help="runs of the quality section")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    print(f"[machine] {machine()}", flush=True)
    if not args.no_speed:
        print(f"\n[forward] paper preset, batch 1, 380 tokens: least of {args.repeats} passes, settings interleaved {args.rounds} times")
        rows = forward_rows(args.repeats, args.rounds)
        base = rows["fp32 plain forward"]
        for k, v in rows.items(): print(f"  {k:34s} {v * 1e3:7.1f} ms  ({base / v:4.2f}x the plain fp32 pass)", flush=True)
        head_to_head(args.edge, args.rounds, args.edge_bf16)

    if not args.no_cli:
        print(f"\n[cli] longdancediff dance --seconds {DANCE_SECONDS:g} (bundled demo model and track; a fresh process: "
              "start-up, music features and writing included)")
        startup()
        sets = [""] + list(args.cli_options)
        walls = {o: [] for o in sets}
        with tempfile.TemporaryDirectory() as tmp:
            for _ in range(args.rounds):                     # interleaved, so that a burst of other work hits all alike
                for o in sets: walls[o].append(cli_wall(o.split(), Path(tmp)))
        print(f"  wall seconds, least (and median) of {args.rounds} interleaved runs:")
        for o, w in walls.items(): print(f"  {o or '(defaults)':28s} {min(w):6.1f} s  ({statistics.median(w):.1f})", flush=True)

    if args.quality:
        print(f"\n[quality] bundled demo model, {DANCE_SECONDS:g} s dances, {args.seeds} runs")
        quality(args.seeds)


if __name__ == "__main__":
    main()
