#!/usr/bin/env python
"""Sampling speed of LongDanceDiff against EDGE, in one process, and of the `longdancediff dance` command.

Sections (each prints its figures and says what is measured and what is extrapolated):
  [forward]  one paper-preset denoiser forward pass (batch 1, 380 tokens): plain fp32, and each lever alone and together:
             `reuse` (music and past embedded once a chunk, the last block computing the 20 future tokens only; exact)
             and bf16 autocast, the bf16 weights plain or packed for oneDNN (exact); the pass of the 20 future tokens
             alone against kept music and past keys and values (what `refresh` does between full passes); the two
             parts of a model with attention='prefix' (the music and past once a chunk, then each step's future tokens
             alone, exact for that model); guidance as two forward passes against one batch of two.
  [dance]    a 20 s paper-preset dance (60 chunks of 20 frames): per setting (sampler, precision, reuse, steps, refresh) one
             chunk timed with `DanceSampler` at its own number of steps, the whole dance extrapolated as 60 chunks
             (chunks are sequential and all cost the same). The default (what `generate` does with no options: the
             paper preset's sampler, steps and precision on this CPU) comes first and is marked; DDIM and
             DPM-Solver++ in fp32/bf16 at 50, 20, 15 and 10 steps, and DDIM 50 in bf16 with the states kept (refresh
             2; 2/4; 3), follow as the alternatives, and the default sampler with attention='prefix' at 50 and 20
             steps (a different network, which must be trained that way; untrained weights time it).
  [edge]     with --edge PATH (an EDGE checkout): its DanceDecoder as EDGE.py builds it (512 wide, 8 layers, 8 heads,
             5 s windows of 150 frames at 30 fps, 4800 Jukebox features), for the same 20 s dance: 7 half-overlapping
             windows in one batch, guidance as its two forward passes, 50 DDIM steps; one step timed per round,
             50 extrapolated. Then the ratio ours / EDGE. Without --edge this section is skipped.
  [full]     with --edge and --full: the whole 20 s dance timed end to end, our default through `generate`, EDGE's
             50 guided steps and our default sampler with attention='prefix', interleaved, with the ratios of each round.
  [default]  the summary: what the default is (read from the paper preset's config and this CPU, as `generate`
             resolves it) and its ratio to EDGE's decoder, extrapolated from one chunk and, with --full, from whole
             dances. `--default-only` times the default and EDGE alone (skipping [forward] and the alternatives).
  [scaling]  with --scaling: whole dances of 20 s, 1 min and 5 min (`--scaling-seconds`) for the bundled demo model
             and the paper preset (untrained weights: time only), each made in a fresh child process: wall and CPU
             seconds per second of dance, the chunk time at the start and at the end of the dance, and the peak
             resident memory (Linux VmHWM) over the process's memory before the dance, beside the bytes of the music
             features and of the dance itself (the parts that must grow with length). `--scaling-paper-steps N` runs the
             paper preset at N steps a chunk instead of its default (it says so): the cost per second is compared
             across lengths at one step count, and a chunk's cost is proportional to its steps.
  [cli]      wall time of `longdancediff dance --seconds 20` (bundled demo model and track; a fresh process each,
             start-up, music features and writing included) with the defaults and with the options given.
  [quality]  with --quality: benchmarks/experiments/sampler_settings.py, the paired study of the samplers, precisions and steps on
             the bundled demo model (`--seeds` dances of `--quality-seconds`), which stores its result in
             benchmarks/results/sampler_settings.json.

    python benchmarks/perf/bench_speed.py --edge PATH --no-cli           # speed; about 5 minutes on one thread
    python benchmarks/perf/bench_speed.py --edge PATH --no-cli --full 2  # and the whole dance, both models; about 12 minutes
    python benchmarks/perf/bench_speed.py --no-speed --no-cli --quality  # quality of the levers (demo model); about 40 minutes
    python benchmarks/perf/bench_speed.py --edge PATH --no-cli --default-only --full 1   # the default against EDGE only
    python benchmarks/perf/bench_speed.py --no-speed --no-cli --scaling --scaling-paper-steps 5   # cost as dances grow

On a CPU without bfloat16 units (no AMX, no AVX512-BF16: `model.fast_bf16` is False) every bf16 row is skipped, and
says so: torch would emulate bfloat16 there, several times slower than fp32, and the default is fp32 anyway.
"""
import argparse, json, shlex, statistics, subprocess, sys, tempfile, time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # benchmarks/: bench_common, the shared helpers
from bench_common import command_line, machine, run_start, store_result
from longdancediff.model import Config, Denoiser, example_inputs, fast_bf16
from longdancediff.data import Normalizer
from longdancediff.sampling import (DanceModel, DanceSampler, idle_motion, precision_context, bf16_weights,
                                    load_dance_model, generate)

DANCE_SECONDS = 20.0
BF16 = fast_bf16("cpu")                  # bfloat16 in hardware; without it the bf16 rows are skipped
NO_BF16 = "skipped: this CPU has no bfloat16 units (bf16 would be emulated, slower than fp32; the default here is fp32)"


def default_setting() -> tuple[str, str, int, tuple]:
    "What `generate` does on this CPU for the paper preset given no options: (sampler, precision, steps, (refresh, late))."
    from longdancediff.model import resolve_precision
    c = Config.from_preset("paper")
    return c.sampler, resolve_precision(c.sample_precision, "cpu"), c.sample_steps, (c.sample_refresh, c.sample_refresh_late)


def setting_name(sampler: str, precision: str, reuse: bool, steps: int, refresh: tuple = (1, 1)) -> str:
    k, m = refresh
    kept = "" if (k, m) == (1, 1) else f", refresh {k}" if k == m else f", refresh {k}/{m}"
    return f"{sampler} {precision}, {'reuse' if reuse else 'plain'}, {steps} steps{kept}"


# (sampler, precision, reuse, (refresh, late)): the step counts shown for each
ONE = (1, 1)
DANCE_SETTINGS = {("ddim", "fp32", False, ONE): (50,), ("ddim", "fp32", True, ONE): (50, 20, 10), ("ddim", "bf16", True, ONE): (50, 20, 10),
                  ("ddim", "bf16", True, (2, 2)): (50,), ("ddim", "bf16", True, (2, 4)): (50,), ("ddim", "bf16", True, (3, 3)): (50,),
                  ("ddim", "bf16", True, (1, 2)): (50,),
                  ("dpm++", "fp32", True, ONE): (30, 20), ("dpm++", "bf16", True, ONE): (30, 20, 15, 10)}

PREFIX_STEPS = (50, 20)        # step counts of the default sampler timed with attention='prefix'

def prefix_name(d: tuple, steps: int) -> str:
    "The row name of the default sampler `d` (from `default_setting`) at `steps` steps with attention='prefix'."
    return f"{d[0]} {d[1]}, prefix attention, {steps} steps"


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
    c = Config.from_preset(preset, **kw)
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
    fast, unpacked = bf16_weights(m), bf16_weights(m, pack=False)
    mp = untrained("paper", attention="prefix").model             # the same network with music and past among themselves
    mu, pa, fu, t = example_inputs(m.config, 1)
    one, zero = torch.ones(1, dtype=torch.bool), torch.zeros(1, dtype=torch.bool)
    with torch.inference_mode():
        with precision_context("cpu", "bf16"):
            nb, nbf, nbu = m.conditioned(mu, pa, 1.0), fast.conditioned(mu, pa, 1.0), unpacked.conditioned(mu, pa, 1.0)
            cond, kept = fast.condition(mu, pa), []
            fast.predict(cond, fu, t, future_only=True, keep=kept)        # the keys and values a refreshing pass keeps
        pcond = mp.condition(mu, pa)
        pmem = mp.remember(pcond)[0]                                      # what a prefix model keeps for its chunk
        settings = {"fp32 plain forward": ("fp32", lambda: m(mu, pa, fu, t)),
                    "fp32 reuse": ("fp32", (lambda f: lambda: f(fu, t))(m.conditioned(mu, pa, 1.0))),
                    "bf16 autocast, plain forward": ("bf16", lambda: m(mu, pa, fu, t)),
                    "bf16 autocast, reuse": ("bf16", lambda: nb(fu, t)),
                    "bf16 weights cast once, unpacked, reuse": ("bf16", lambda: nbu(fu, t)),
                    "bf16 weights cast once and packed, reuse": ("bf16", lambda: nbf(fu, t)),
                    "bf16 packed, future tokens alone": ("bf16", lambda: fast.predict_future(cond, kept, fu, t)),
                    "fp32 prefix attention, music and past once": ("fp32", lambda: mp.remember(pcond)),
                    "fp32 prefix attention, a step (future alone)": ("fp32", lambda: mp.predict_future(pcond, pmem, fu, t)),
                    "fp32 plain, attention on the math backend": ("fp32", lambda: math_attention(lambda: m(mu, pa, fu, t))),
                    "fp32 guidance as two forwards": ("fp32", lambda: (m(mu, pa, fu, t, music_mask=one), m(mu, pa, fu, t, music_mask=zero))),
                    "fp32 guidance, one batch of two": ("fp32", lambda: m.guided(mu, pa, fu, t, 2.0))}
    if not BF16:
        print(f"  bf16 rows {NO_BF16}")
        settings = {k: v for k, v in settings.items() if v[0] != "bf16"}
    rows = {k: [] for k in settings}
    for _ in range(rounds):
        for k, (prec, f) in settings.items():
            with precision_context("cpu", prec): rows[k].append(best(f, n))
    return {k: min(v) for k, v in rows.items()}


def chunk_seconds(dm: DanceModel, steps: int, precision: str, reuse: bool, sampler: str = "ddim", refresh: tuple = ONE) -> float:
    "Wall seconds of one `DanceSampler` chunk (music window, `steps` steps of `sampler`, decoding), after one warm-up chunk."
    c = dm.config
    music = np.random.default_rng(0).normal(size=(int(DANCE_SECONDS * c.fps), c.music_dim)).astype(np.float32)
    s = DanceSampler(dm.model, dm.motion_norm, dm.music_norm, [music], [len(music)], [0], [idle_motion(c.past_len)],
                     sampler=sampler, steps=steps, precision=precision, reuse=reuse, refresh=refresh)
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


def whole_dance(dm: DanceModel, sampler: str | None = None, precision: str | None = None, steps: int | None = None,
                refresh: tuple | None = None) -> float:
    """Wall seconds of `generate` making the whole 20 s dance (random music features), nothing extrapolated; each
    setting left as None is the model's default, so `whole_dance(dm)` times `generate` with no options."""
    c = dm.config
    music = np.random.default_rng(0).normal(size=(int(DANCE_SECONDS * c.fps), c.music_dim)).astype(np.float32)
    t0 = time.perf_counter()
    generate(dm, music, sampler=sampler, precision=precision, steps=steps, refresh=refresh)
    return time.perf_counter() - t0


def edge_dance(net, x, cond, t, steps: int = 50) -> float:
    "Wall seconds of `steps` guided EDGE denoiser calls (two forward passes each) for its 7 windows: its whole dance."
    t0 = time.perf_counter()
    with torch.inference_mode():
        for _ in range(steps): net.guided_forward(x, cond, t, 2.0)
    return time.perf_counter() - t0


def default_name() -> str:
    "The row name of the default (`default_setting`, with reuse, as `generate` runs it)."
    d = default_setting()
    return setting_name(d[0], d[1], True, d[2], d[3])


def head_to_head(edge_path, rounds: int, edge_bf16: bool = False, full: int = 0, full_default: bool = True,
                 default_only: bool = False) -> dict:
    """Our 20 s paper-preset dance per setting and EDGE's, measured interleaved in `rounds` rounds (least of the rounds).
    `default_only`: our default alone (no alternatives, no prefix rows). Returns what it measured: the default's name,
    the extrapolated dance seconds per row, EDGE's, the ratios, and the whole-dance rounds of `full`."""
    n_chunks = int(DANCE_SECONDS * 60 // 20)
    dm, dm_prefix = untrained("paper"), untrained("paper", attention="prefix")
    if edge_bf16 and not BF16: print(f"\n[edge] EDGE under bf16 {NO_BF16}")
    edge = {"fp32": [], "bf16": []} if edge_bf16 and BF16 else {"fp32": []}
    if edge_path is not None:
        net, (x, cond, t) = edge_net(edge_path)
    d = default_setting()
    default = setting_name(d[0], d[1], True, d[2], d[3])
    settings = {} if default_only else {k: v for k, v in DANCE_SETTINGS.items() if BF16 or k[1] != "bf16"}
    if not BF16 and not default_only: print(f"\n[dance] bf16 settings {NO_BF16}")
    keys = dict.fromkeys([*settings, (d[0], d[1], True, d[3])])
    counts = {k: sorted(set(settings.get(k, ())) | ({d[2]} if k == (d[0], d[1], True, d[3]) else set()), reverse=True)
              for k in keys}
    ours = {(k, n): [] for k in keys for n in counts[k]}
    prefix = {} if default_only else {n: [] for n in PREFIX_STEPS}     # the default sampler with attention='prefix'
    for _ in range(rounds):
        for ((smp, p, r, f), n), v in ours.items(): v.append(chunk_seconds(dm, n, p, r, smp, f))
        for n, v in prefix.items(): v.append(chunk_seconds(dm_prefix, n, d[1], True, d[0]))
        if edge_path is not None:
            for p in edge:
                with precision_context("cpu", p): edge[p].append(best(lambda: net.guided_forward(x, cond, t, 2.0), 1))
    print(f"\n[dance] paper preset (untrained weights: speed only), a {DANCE_SECONDS:g} s dance = {n_chunks} chunks. Per setting "
          f"one chunk timed with `DanceSampler` at the setting's own number of steps; the dance is EXTRAPOLATED as "
          f"{n_chunks} x the chunk. Least of {rounds} interleaved rounds.")
    rows = {}
    for ((smp, p, r, f), n), v in ours.items():
        rows[setting_name(smp, p, r, n, f)] = n_chunks * min(v)
        print(f"  {setting_name(smp, p, r, n, f):40s} {min(v) * 1e3:7.1f} ms a chunk", flush=True)
    for n, v in prefix.items():
        rows[prefix_name(d, n)] = n_chunks * min(v)
        print(f"  {prefix_name(d, n):40s} {min(v) * 1e3:7.1f} ms a chunk", flush=True)
    rows = {default: rows[default], **{k: v for k, v in rows.items() if k != default}}     # the default first
    for k, v in rows.items(): print(f"  {k:40s} {v:7.1f} s for the dance" + ("   <- the default (generate, no options)" if k == default else ""))
    out = dict(default=default, default_setting=dict(sampler=d[0], precision=d[1], steps=d[2], refresh=list(d[3])),
               rounds=rounds, chunks=n_chunks, dance_s=rows, edge_s=None, ratio=None, full=None)
    if edge_path is None:
        print("\n[edge] skipped: pass --edge PATH (a Stanford-TML/EDGE checkout) to time EDGE's DanceDecoder in this process")
        print(f"\n[default] {default} (generate with no options, on this CPU): {rows[default]:.1f} s for a "
              f"{DANCE_SECONDS:g} s dance (60 x one timed chunk); no ratio to EDGE without --edge")
        return out
    print(f"\n[edge] EDGE DanceDecoder from {edge_path} as EDGE.py builds it: 7 windows of 150 frames in one batch, guidance = "
          f"two forward passes; one step timed per round (interleaved with ours), 50 steps EXTRAPOLATED")
    e = {p: 50 * min(v) for p, v in edge.items()}
    for p in edge: print(f"  EDGE {p}: {min(edge[p]):5.2f} s a step -> {e[p]:6.1f} s for the dance")
    print("  ratio ours / EDGE (same process, same threads):")
    for k, v in rows.items():
        print(f"    ours {k:40s} / EDGE fp32 {v / e['fp32']:5.2f}" + (f"    / EDGE bf16 {v / e['bf16']:5.2f}" if "bf16" in e else "")
              + ("   <- the default" if k == default else ""))
    out.update(edge_s=e, ratio={k: v / e["fp32"] for k, v in rows.items()})
    w_ours = []
    if full:
        with_prefix = not default_only
        print(f"\n[full] the whole {DANCE_SECONDS:g} s dance, nothing extrapolated: our default (`generate` with no options: "
              f"{default}) and EDGE's 50 guided steps, interleaved, {full} rounds")
        if with_prefix:
            print(f"  and the same sampler with attention='prefix' ({prefix_name(d, d[2])})"
                  + ("" if full_default else "; our default's whole dance skipped (--no-full-default)"))
        w_prefix, w_edge = [], []
        for i in range(full):
            if full_default: w_ours.append(whole_dance(dm))                 # generate with no options: the default
            w_edge.append(edge_dance(net, x, cond, t))
            if with_prefix: w_prefix.append(whole_dance(dm_prefix, *d))
            print(f"  round {i + 1}: " + (f"ours {w_ours[-1]:6.1f} s, ratio {w_ours[-1] / w_edge[-1]:4.2f}; " if full_default else "")
                  + f"EDGE {w_edge[-1]:6.1f} s" + (f"; prefix {w_prefix[-1]:6.1f} s, ratio {w_prefix[-1] / w_edge[-1]:4.2f}"
                                                   if with_prefix else ""), flush=True)
        for name, w in (("ours", w_ours), ("prefix", w_prefix)):
            if not w: continue
            r = np.array(w) / np.array(w_edge)
            print(f"  {name:6s} least {min(w):6.1f} s, EDGE {min(w_edge):.1f} s; ratio {name} / EDGE per round: mean {r.mean():.2f}, "
                  f"range {r.min():.2f} to {r.max():.2f}")
        out["full"] = dict(ours_s=w_ours, edge_s=w_edge, prefix_s=w_prefix)
    whole = "" if not w_ours else (f"; whole dances, nothing extrapolated: " + ", ".join(
        f"{a / b:.2f}" for a, b in zip(w_ours, out["full"]["edge_s"])) + f" in {len(w_ours)} round(s)")
    print(f"\n[default] {default} (generate with no options, on this CPU) takes {out['ratio'][default]:.2f} times EDGE's "
          f"fp32 decoder for a {DANCE_SECONDS:g} s dance (60 x one timed chunk against 50 x one timed step){whole}")
    return out


SCALING_SECONDS = (20.0, 60.0, 300.0)
SCALING_MODELS = ("bundled", "paper")


def scaling_model(which: str) -> DanceModel:
    "'bundled': the bundled demo model (trained); 'paper': the paper preset with untrained weights (time and memory only)."
    if which == "bundled":
        from longdancediff.cli import bundled_checkpoint
        return load_dance_model(bundled_checkpoint())
    if which == "paper": return untrained("paper")
    raise ValueError(f"scaling model {which!r}: expected one of {SCALING_MODELS}")


def scaling_run(which: str, seconds: float, steps: int | None = None, threads: int = 1) -> dict:
    """In this process: one whole dance of `seconds` (random music features) by model `which` (`scaling_model`) at its
    default settings, `steps` steps a chunk where given, one `DanceSampler` chunk after another, each chunk timed. The
    peak-memory mark is reset after a short warm-up dance, so `peak_kb` is this dance's peak. Returns wall and CPU
    seconds, the chunk times, the resident memory before the dance and its peak (kB), and the bytes of the music
    features and of the dance made."""
    sys.path.insert(0, str(Path(__file__).parent))
    from bench_sampling import rss_kb, reset_peak
    torch.set_num_threads(threads)
    dm = scaling_model(which)
    c = dm.config
    music = np.random.default_rng(0).normal(size=(int(round(seconds * c.fps)), c.music_dim)).astype(np.float32)

    def sampler(m):
        return DanceSampler(dm.model, dm.motion_norm, dm.music_norm, [m], [len(m)], [0], [idle_motion(c.past_len)],
                            steps=steps)
    with torch.inference_mode():
        warm = sampler(music[:2 * c.future_len])                   # allocator, kernels, packed weights
        while not warm.done: warm.step()
        exact = reset_peak()
        before = rss_kb()["VmRSS"]
        s = sampler(music)
        chunk_s = []
        t0, c0 = time.perf_counter(), time.process_time()
        while not s.done:
            t1 = time.perf_counter(); s.step(); chunk_s.append(time.perf_counter() - t1)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        d = s.dances()[0]
    r = rss_kb()
    return dict(model=which, preset=c.preset, seconds=seconds, frames=len(d), chunks=len(chunk_s), sampler=s.sampler,
                steps=s.steps, default_steps=c.sample_steps if s.sampler == "ddim" else None, precision=s.precision,
                refresh=list(s.refresh), threads=threads, wall_s=wall, cpu_s=cpu, chunk_s=chunk_s,
                before_kb=before, peak_kb=r["VmHWM"], peak_exact=exact, music_kb=music.nbytes / 1024,
                dance_kb=(d.poses.nbytes + d.trans.nbytes + d.joints.nbytes) / 1024)


def scaling_child(which: str, seconds: float, steps: int | None = None, threads: int = 1, timeout: float = 7200) -> dict:
    "`scaling_run` in a fresh child process (its own peak memory, nothing left over from earlier rows)."
    code = (f"import json, sys\nsys.path.insert(0, {str(Path(__file__).parent)!r})\n"
            f"from bench_speed import scaling_run\n"
            f"print(json.dumps(scaling_run({which!r}, {float(seconds)!r}, {steps!r}, {int(threads)!r})))\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=timeout)
    if res.returncode: raise RuntimeError(f"scaling row {which} {seconds:g} s failed:\n{res.stderr[-3000:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def _edge_ends(xs: list, share: float = 0.1) -> tuple[float, float]:
    "Median of the first and of the last `share` of `xs` (at least one each)."
    k = max(1, int(round(len(xs) * share)))
    return float(np.median(xs[:k])), float(np.median(xs[-k:]))


def scaling(models, lengths, paper_steps: int | None, threads: int) -> list[dict]:
    "The scaling rows: per model and length, `scaling_child`, printed as it ends."
    print(f"\n[scaling] whole dances at each length, one fresh child process each ({threads} thread(s)); the music is random "
          "features (timing and memory do not depend on it); the paper preset has untrained weights (time only)")
    if paper_steps is not None and "paper" in models:
        print(f"  NOTE: the paper preset runs {paper_steps} sampling steps a chunk here, not its default "
              f"{Config.from_preset('paper').sample_steps}, so that its 5 min dance fits; a chunk's cost is proportional "
              "to its steps (plus a fixed part a chunk), and the cost per second of dance is compared across lengths at this "
              "one step count")
    print(f"  {'model':8s} {'length':>7s} {'chunks':>6s} {'steps':>5s} {'wall s':>8s} {'wall s/s':>8s} {'CPU s/s':>8s} "
          f"{'chunk ms first/last 10 %':>25s} {'before MiB':>10s} {'peak MiB':>8s} {'peak-before':>11s} {'music+dance MiB':>15s}")
    rows = []
    for which in models:
        for L in lengths:
            r = scaling_child(which, L, paper_steps if which == "paper" else None, threads)
            a, b = _edge_ends(r["chunk_s"])
            r.update(wall_per_s=r["wall_s"] / L, cpu_per_s=r["cpu_s"] / L, chunk_first_ms=a * 1e3, chunk_last_ms=b * 1e3)
            rows.append(r)
            grow = (r["music_kb"] + r["dance_kb"]) / 1024
            print(f"  {which:8s} {L:6g}s {r['chunks']:6d} {r['steps']:5d} {r['wall_s']:8.1f} {r['wall_per_s']:8.3f} "
                  f"{r['cpu_per_s']:8.3f} {a * 1e3:12.1f} / {b * 1e3:10.1f} {r['before_kb'] / 1024:10.1f} "
                  f"{r['peak_kb'] / 1024:8.1f} {(r['peak_kb'] - r['before_kb']) / 1024:11.1f} {grow:15.2f}"
                  + ("" if r["peak_exact"] else "  (peak mark not resettable here: the process's peak)"), flush=True)
    for which in models:
        rs = [r for r in rows if r["model"] == which]
        if len(rs) < 2: continue
        lo, hi = rs[0], rs[-1]
        print(f"  {which}: from {lo['seconds']:g} s to {hi['seconds']:g} s of dance, CPU seconds per second of dance x"
              f"{hi['cpu_per_s'] / lo['cpu_per_s']:.2f}, wall x{hi['wall_per_s'] / lo['wall_per_s']:.2f}; peak memory over "
              f"the memory before the dance {(lo['peak_kb'] - lo['before_kb']) / 1024:.1f} -> "
              f"{(hi['peak_kb'] - hi['before_kb']) / 1024:.1f} MiB; music features and dance "
              f"{(lo['music_kb'] + lo['dance_kb']) / 1024:.2f} -> {(hi['music_kb'] + hi['dance_kb']) / 1024:.2f} MiB "
              "(these grow with the length, and are in the memory before the dance or in its peak)")
    return rows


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


def quality(seeds: int, seconds: float) -> None:
    "The paired study of the sampler settings on the demo model: `sampler_settings.py`, which also stores its result."
    sys.path.insert(0, str(Path(__file__).parent))
    import sampler_settings
    sampler_settings.main(["--dances", str(seeds), "--seconds", f"{seconds:g}"])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--edge", type=Path, help="an EDGE checkout (Stanford-TML/EDGE): time its DanceDecoder too")
    ap.add_argument("--edge-bf16", action="store_true", help="also time EDGE under bf16 autocast (slow on CPU: see the notes)")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    ap.add_argument("--repeats", type=int, default=3, help="timed forward passes per setting and round (the least is kept)")
    ap.add_argument("--rounds", type=int, default=3, help="interleaved rounds of the timings (the least is reported)")
    ap.add_argument("--full", type=int, default=0, metavar="ROUNDS", help="with --edge: also time the whole dance, ours at the "
                    "default and EDGE's, nothing extrapolated, in ROUNDS interleaved rounds (about 4 minutes a round on one thread)")
    ap.add_argument("--no-full-default", action="store_true", help="with --full: skip our default's whole dance (about "
                    "600 s on a CPU without bfloat16 units) and time EDGE's and the prefix model's only")
    ap.add_argument("--no-cli", action="store_true", help="skip the `longdancediff dance` timings")
    ap.add_argument("--cli-options", nargs="*", default=["--precision bf16", "--steps 10"],
                    help="option sets for the `dance` timings besides the defaults")
    ap.add_argument("--no-speed", action="store_true", help="skip the forward, dance and EDGE timings")
    ap.add_argument("--quality", action="store_true",
                    help="the paired quality study of the settings on the demo model (runs benchmarks/experiments/sampler_settings.py)")
    ap.add_argument("--default-only", action="store_true", help="time the default alone against EDGE (no [forward] rows, "
                    "no alternatives, no prefix rows): the ratio in the fewest minutes")
    ap.add_argument("--scaling", action="store_true", help="the scaling rows: whole dances at each --scaling-seconds, time "
                    "per second of dance and peak memory, each in a child process")
    ap.add_argument("--scaling-seconds", type=float, nargs="+", default=list(SCALING_SECONDS), metavar="S",
                    help="dance lengths of the scaling rows (default 20 60 300)")
    ap.add_argument("--scaling-models", nargs="+", default=list(SCALING_MODELS), choices=SCALING_MODELS,
                    help="models of the scaling rows (default: bundled paper)")
    ap.add_argument("--scaling-paper-steps", type=int, metavar="N", help="sampling steps a chunk for the paper preset's "
                    "scaling rows (default: its own, 50): fewer make its 5 min dance fit; the output says so")
    ap.add_argument("--out", type=Path, help="store what was measured ([dance]/[edge]/[full]/[default] and [scaling]) as "
                    "JSON, with the command, the code's version and the machine")
    ap.add_argument("--seeds", type=int, default=32, help="dances of the quality section (default 32)")
    ap.add_argument("--quality-seconds", type=float, default=6.0, help="length of each dance of the quality section (default 6)")
    args = ap.parse_args(argv)
    if args.threads < 1: ap.error("--threads must be at least 1")
    if any(not 0 < x <= 3600 for x in args.scaling_seconds): ap.error("--scaling-seconds: each length in (0, 3600]")
    if args.scaling_paper_steps is not None and not 1 <= args.scaling_paper_steps <= 1000:
        ap.error("--scaling-paper-steps must be between 1 and 1000")
    if args.edge is not None and not (args.edge / "model" / "model.py").is_file():
        ap.error(f"--edge {args.edge}: no model/model.py there (expected a Stanford-TML/EDGE checkout)")
    start = run_start() if args.out else None
    torch.set_num_threads(args.threads)
    print(f"[machine] {machine()}", flush=True)
    result = dict(machine=machine(), threads=args.threads)
    if not args.no_speed:
        if not args.default_only:
            print(f"\n[forward] paper preset, batch 1, 380 tokens: least of {args.repeats} passes, settings interleaved {args.rounds} times")
            rows = forward_rows(args.repeats, args.rounds)
            base = rows["fp32 plain forward"]
            for k, v in rows.items(): print(f"  {k:42s} {v * 1e3:7.1f} ms  ({base / v:4.2f}x the plain fp32 pass)", flush=True)
            result["forward_s"] = rows
        result["dance"] = head_to_head(args.edge, args.rounds, args.edge_bf16, args.full, not args.no_full_default,
                                       args.default_only)

    if args.scaling:
        result["scaling"] = scaling(args.scaling_models, args.scaling_seconds, args.scaling_paper_steps, args.threads)
        result["scaling_paper_steps"] = args.scaling_paper_steps

    if not args.no_cli:
        print(f"\n[cli] longdancediff dance --seconds {DANCE_SECONDS:g} (bundled demo model and track; a fresh process: "
              "start-up, music features and writing included)")
        startup()
        sets = [""] + [o for o in args.cli_options if BF16 or "bf16" not in o.split()]
        if len(sets) < 1 + len(args.cli_options): print(f"  options with bf16 {NO_BF16}")
        walls = {o: [] for o in sets}
        with tempfile.TemporaryDirectory() as tmp:
            for _ in range(args.rounds):                     # interleaved, so that a burst of other work hits all alike
                for o in sets: walls[o].append(cli_wall(o.split(), Path(tmp)))
        print(f"  wall seconds, least (and median) of {args.rounds} interleaved runs:")
        for o, w in walls.items(): print(f"  {o or '(defaults)':28s} {min(w):6.1f} s  ({statistics.median(w):.1f})", flush=True)

    if args.quality:
        print(f"\n[quality] bundled demo model, {args.seeds} dances of {args.quality_seconds:g} s per setting")
        quality(args.seeds, args.quality_seconds)
    if args.out:
        given = list(sys.argv[1:] if argv is None else argv)
        result["command"] = command_line(given, __file__)
        store_result(args.out, result, start, given, __file__)
        print(f"written {args.out}")
    return result


if __name__ == "__main__":
    main()
