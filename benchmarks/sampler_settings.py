#!/usr/bin/env python
"""Does a faster sampler setting change the dances? Paired differences on the full-attention demo model.

The model under study is the demo preset with the paper's full attention (`benchmarks/models/demo_full.pt`, trained
like the bundled model but with attention='full'), whose every diffusion step is a full pass, as the paper preset's
are; the bundled model's network (attention='prefix') samples exactly with the music and past run once a chunk, and
has no kept states to approximate. A setting is a
sampler, a precision and a number of steps, written "ddim fp32 50", optionally with "r<k>" for the music and past
tokens recomputed at every k-th step only ("ddim bf16 50 r3", `generate(refresh=3)`) or every k-th while t > T/2
and every m-th after ("ddim bf16 50 r2/4", `generate(refresh=(2, 4))`). For `--dances` synthesized songs (song i at its
own tempo, seed i) each setting makes the same dances: same music, same seed, only the setting changed. Per dance:
freezing rate, Beat Align, foot sliding, mean joint speed. Per set, against toy ground-truth dances to the same songs
(`data.toy_dance`): FID_k, FID_g, Dist_k, Dist_g.

Each setting is compared with the baseline (`--baseline`, default DDIM in fp32 at 50 steps, the paper preset's
sampler) by the paired relative difference `mean(setting - baseline) / mean(baseline)`: for the per-dance metrics a
95 % t interval over the dances, for the set metrics a paired bootstrap over the dances (the same resampled dances for
both settings; the ground truth is fixed). FID and Dist are computed in the ground truth's standardized units, over
the feature dimensions that vary in it. A setting passes the 5 % bar for a metric when its whole interval lies within
+-5 %.

    python benchmarks/sampler_settings.py --dances 32 --seconds 6 --jobs 2     # about 10 minutes wall on 2 quiet cores

The result is written to benchmarks/results/sampler_settings.json (with the command, the seeds and the package version).
"""
import argparse, json, shlex, sys, time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import torch

import longdancediff
from bench_common import DEMO_FULL, DEMO_FULL_NAME, machine, run_start, store_result
from longdancediff.files import atomic_path, check_number
from longdancediff.sampling import load_dance_model, generate
from longdancediff.music import music_features, beat_column
from longdancediff.toy_music import synth_music
from longdancediff.data import toy_dance
from longdancediff.metrics import (freezing_rate, beat_align, foot_sliding, prepare_dance, kinetic_features,
                                   geometric_features, fid, diversity)

DEFAULT_SETTINGS = ("ddim fp32 50", "ddim bf16 50", "ddim bf16 50 r2/4", "ddim bf16 50 r2", "ddim bf16 50 r2/3",
                    "ddim bf16 50 r3", "ddim bf16 50 r3/2", "ddim bf16 50 r4/2", "ddim bf16 40 r2",
                    "ddim fp32 100", "ddim fp32 20", "ddim bf16 20", "ddim fp32 10",
                    "dpm++ fp32 10", "dpm++ fp32 15", "dpm++ fp32 20", "dpm++ bf16 20", "dpm++ fp32 30")
BASE = "ddim fp32 50"                  # the paper preset's sampler


def parse_setting(name: str) -> dict:
    """'<sampler> <precision> <steps>', optionally followed by 'r<k>' (the music and past tokens recomputed at every k-th
    step only, `refresh=k`) or 'r<k>/<m>' (every m-th once t <= T/2, `refresh=(k, m)`) -> the keyword arguments of
    `generate`; a ValueError names what is wrong."""
    from longdancediff.diffusion import SAMPLERS
    from longdancediff.model import PRECISIONS
    parts = name.split()
    refresh = (parts[3][1:] if len(parts) == 4 and parts[3].startswith("r") else "1" if len(parts) == 3 else "").split("/")
    if len(parts) not in (3, 4) or parts[0] not in SAMPLERS or parts[1] not in PRECISIONS or not parts[2].isdigit() \
            or len(refresh) > 2 or not all(k.isdigit() and int(k) >= 1 for k in refresh):
        raise ValueError(f"setting {name!r}: expected '<sampler> <precision> <steps> [r<k>[/<m>]]' with a sampler in {SAMPLERS} "
                         f"and a precision in {PRECISIONS}, e.g. 'dpm++ bf16 20' or 'ddim bf16 50 r2/4'")
    return dict(sampler=parts[0], precision=parts[1], steps=int(parts[2]), refresh=(int(refresh[0]), int(refresh[-1])))


DANCE_METRICS = ("freezing", "beat_align", "foot_sliding", "speed")
SET_METRICS = ("FID_k", "FID_g", "Dist_k", "Dist_g")
BAR = 0.05
OUT = Path(__file__).parent / "results" / "sampler_settings.json"


def demo_model(checkpoint: Path | None = None):
    "The model under study: `checkpoint` (a training checkpoint or run directory), or the full-attention demo model."
    return load_dance_model(DEMO_FULL if checkpoint is None else checkpoint)


def songs(n: int, seconds: float, feature_set: str, first: int = 0) -> list[dict]:
    """Synthesized songs `first` to `first + n - 1`, each `seconds` + 2 s long, tempos spread over 90 to 150 BPM: features
    and beat frames of each. Song i is the same in every study, so studies with disjoint ranges share no song."""
    out = []
    for i in range(first, first + n):
        bpm = 90.0 + 60.0 * ((i * 0.618034) % 1.0)                  # tempos spread evenly, not in order of i
        audio, sr, _ = synth_music(bpm, seconds + 2, seed=100 + i)
        f = music_features(audio, sr, feature_set=feature_set)
        out.append(dict(bpm=bpm, feats=f, beats=np.flatnonzero(f[:, beat_column(feature_set)] > 0.5)))
    return out


def run_setting(name: str, feats: list, seconds: float, cache: Path | None = None,
                checkpoint: Path | None = None, first: int = 0) -> tuple[list[np.ndarray], float]:
    """Joints `(T, 24, 3)` of one dance per song (seed `first + j` for the j-th song, song `first + j`) at setting `name`,
    and the wall seconds. With `cache` (a directory), a finished setting is stored there and read back by a later run
    with the same songs, length and model."""
    who = "" if checkpoint is None else Path(checkpoint).stem + "_"
    span = f"{len(feats)}" if first == 0 else f"{first}+{len(feats)}"
    f = None if cache is None else Path(cache) / f"{who}{name.replace(' ', '_').replace('/', '-')}_{span}x{seconds:g}s.npz"
    if f is not None and f.exists():
        z = np.load(f)
        return list(z["joints"]), float(z["wall"])
    torch.set_num_threads(1)
    dm = demo_model(checkpoint)
    t0 = time.perf_counter()
    ds = generate(dm, feats, seconds=seconds, seed=list(range(first, first + len(feats))), **parse_setting(name))
    wall = time.perf_counter() - t0
    if f is not None:
        f.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(f) as tmp:
            with open(tmp, "wb") as fh: np.savez(fh, joints=np.stack([d.joints for d in ds]), wall=wall)
    return [d.joints for d in ds], wall


def mean_speed(j: np.ndarray, fps: float = 60.0) -> float:
    "Mean joint speed of `(T, 24, 3)` in m/s."
    return float(np.linalg.norm(np.diff(j, axis=0), axis=-1).mean() * fps)


def dance_metrics(joints: list, beats: list) -> dict:
    "Per-dance metrics: lists of one number per dance."
    return dict(freezing=[float(freezing_rate(j)) for j in joints],
                beat_align=[beat_align(j, b[b < len(j)]) for j, b in zip(joints, beats)],
                foot_sliding=[float(foot_sliding(j)) for j in joints],
                speed=[mean_speed(j) for j in joints])


def features(joints: list, n: int) -> tuple[np.ndarray, np.ndarray]:
    "Kinetic `(N, 72)` and geometric features of the dances' first `n` frames (the benchmark convention)."
    P = [prepare_dance(j, n) for j in joints]
    return np.stack([kinetic_features(p) for p in P]), np.stack([geometric_features(p) for p in P])


def gt_scaled(x: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Features `x` `(N, D)` standardized by the ground truth `ref`'s mean and spread, keeping only the dimensions that
    vary in `ref`: the toy ground truth holds some geometric features constant, and dividing by their zero spread
    would let them drown every other dimension."""
    sd = ref.std(0)
    keep = sd > 1e-6 * max(float(sd.max()), 1e-12)
    return (x[:, keep] - ref.mean(0)[keep]) / sd[keep]

def set_metrics(kp, gp, kg, gg, idx=None) -> dict:
    "FID and Dist of the dances `idx` (all if None) against the ground truth, in the ground truth's standardized units."
    if idx is not None: kp, gp = kp[idx], gp[idx]
    k, g, k0, g0 = gt_scaled(kp, kg), gt_scaled(gp, gg), gt_scaled(kg, kg), gt_scaled(gg, gg)
    return dict(FID_k=fid(k, k0, normalize=False), FID_g=fid(g, g0, normalize=False),
                Dist_k=diversity(k), Dist_g=diversity(g))


def feature_shift(feats_b, feats_o, gt) -> dict:
    """How far each dance's kinetic and geometric features moved from the baseline's dance, in the ground truth's
    standardized units: `{"k": [...], "g": [...]}`, one distance per dance, and the baseline dances' own distances from
    the ground truth's mean (`"k_norm"`, `"g_norm"`) for scale."""
    out = {}
    for name, b, o, ref in (("k", feats_b[0], feats_o[0], gt[0]), ("g", feats_b[1], feats_o[1], gt[1])):
        zb, zo = gt_scaled(b, ref), gt_scaled(o, ref)
        out[name] = np.linalg.norm(zo - zb, axis=1).tolist()
        out[name + "_norm"] = np.linalg.norm(zb, axis=1).tolist()
    return out


def t_interval(d: np.ndarray) -> float:
    "Half-width of the 95 % t interval of the mean of `d` (`evaluate.mean_interval`)."
    from longdancediff.evaluate import mean_interval
    return mean_interval(d)[1]


def paired_dance(base: list, other: list) -> dict:
    "Relative paired difference of a per-dance metric: mean, 95 % interval, and the absolute ones."
    b, o = np.asarray(base, float), np.asarray(other, float)
    d, mb = o - b, b.mean()
    mu, hw = float(d.mean()), t_interval(d)
    if mb != 0: rel = (mu / mb, hw / abs(mb))
    else: rel = (0.0, 0.0) if not d.any() else (float("nan"), float("nan"))   # both all zero: no change at all
    return dict(base_mean=float(mb), mean=float(o.mean()), diff=mu, diff_hw=hw, rel=rel[0], rel_lo=rel[0] - rel[1],
                rel_hi=rel[0] + rel[1])


def paired_set(feats_b, feats_o, gt, boot: int, rng) -> dict:
    "Relative paired difference of the set metrics: the point value and a 2.5-97.5 % paired bootstrap interval."
    base, other = set_metrics(*feats_b, *gt), set_metrics(*feats_o, *gt)
    n = len(feats_b[0])
    rels = {k: [] for k in SET_METRICS}
    for _ in range(boot):
        idx = rng.integers(0, n, n)
        b, o = set_metrics(*feats_b, *gt, idx), set_metrics(*feats_o, *gt, idx)
        for k in SET_METRICS:
            if b[k] > 0: rels[k].append((o[k] - b[k]) / b[k])     # a resample of one dance repeated has no spread
    out = {}
    for k in SET_METRICS:
        lo, hi = np.percentile(rels[k], [2.5, 97.5])
        out[k] = dict(base_mean=base[k], mean=other[k], rel=(other[k] - base[k]) / base[k], rel_lo=float(lo), rel_hi=float(hi))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dances", type=int, default=32, help="songs, one dance each per setting (at least 8; default 32)")
    ap.add_argument("--first", type=int, default=0, help="the first song and seed (default 0): a study with --first N "
                    "uses songs and seeds N to N + dances - 1, none of those of a study over 0 to N - 1")
    ap.add_argument("--seconds", type=float, default=6.0, help="length of each dance (default 6)")
    ap.add_argument("--jobs", type=int, default=1, help="settings run side by side in separate processes (default 1)")
    ap.add_argument("--boot", type=int, default=500, help="bootstrap resamples for the set metrics (default 500)")
    ap.add_argument("--cache", type=Path, help="a directory keeping each finished setting's dances (a rerun reuses them)")
    ap.add_argument("--checkpoint", type=Path, help="study this trained model (a checkpoint or run directory) instead of the "
                    "full-attention demo model (benchmarks/models/demo_full.pt); the songs are synthesized in its feature set, the set "
                    "scores stay against toy dances")
    ap.add_argument("--out", type=Path, default=OUT, help=f"where the JSON goes (default {OUT})")
    ap.add_argument("--baseline", default=BASE, help=f"the setting the others are compared with (default {BASE!r})")
    ap.add_argument("--settings", default=",".join(DEFAULT_SETTINGS), help="comma-separated settings to compare "
                    f"(default: {','.join(DEFAULT_SETTINGS)})")
    a = ap.parse_args(argv)
    start = run_start()
    names = [a.baseline] + [k.strip() for k in a.settings.split(",") if k.strip() and k.strip() != a.baseline]
    try: settings = {k: parse_setting(k) for k in names}
    except ValueError as e: ap.error(str(e))
    n = check_number("--dances", a.dances, 8, 1000, integer=True)     # fewer make the bootstrap degenerate
    seconds = check_number("--seconds", a.seconds, 2, 120)
    jobs = check_number("--jobs", a.jobs, 1, len(settings), integer=True)
    first = check_number("--first", a.first, 0, 10**6, integer=True)
    torch.set_num_threads(1)
    print(f"[machine] {machine()}; one torch thread per setting, {jobs} job(s)", flush=True)
    c = demo_model(a.checkpoint).config
    t0 = time.perf_counter()
    ss = songs(n, seconds, c.feature_set, first)
    feats, beats = [s["feats"] for s in ss], [s["beats"] for s in ss]
    frames = int(round(seconds * c.fps))
    gt = [toy_dance(np.flatnonzero(s["feats"][:, beat_column(c.feature_set)] > 0.5) / c.fps, frames, seed=first + i).joints
          for i, s in enumerate(ss)]
    print(f"{n} songs and their toy ground truth in {time.perf_counter() - t0:.1f} s", flush=True)
    with ProcessPoolExecutor(jobs) if jobs > 1 else _Serial() as pool:
        futs = {k: pool.submit(run_setting, k, feats, seconds, a.cache, a.checkpoint, first) for k in settings}
        runs = {}
        for k, f in futs.items():
            runs[k] = f.result(); print(f"  {k}: {n} dances of {seconds:g} s in {runs[k][1]:.1f} s", flush=True)
    per = {k: dance_metrics(j, beats) for k, (j, _) in runs.items()}
    fe = {k: features(j, frames) for k, (j, _) in runs.items()}
    gtf = features(gt, frames)
    rng = np.random.default_rng(0)
    comp = {}
    base = a.baseline
    for k in settings:
        if k == base: continue
        comp[k] = {m: paired_dance(per[base][m], per[k][m]) for m in DANCE_METRICS}
        comp[k].update(paired_set(fe[base], fe[k], gtf, a.boot, rng))
        comp[k]["passes_5pct"] = {m: bool(-BAR < v["rel_lo"] and v["rel_hi"] < BAR) for m, v in comp[k].items()}
    shift = {k: feature_shift(fe[base], fe[k], gtf) for k in settings if k != base}
    report(comp, per, fe, gtf, runs, base, shift, first)
    given = list(sys.argv[1:] if argv is None else argv)
    for i in range(len(given) - 1, -1, -1):                 # the cache directory changes no number: leave it out
        if given[i] == "--cache": del given[i:i + 2]
        elif given[i].startswith("--cache="): del given[i]
    res = dict(command="python benchmarks/sampler_settings.py " + shlex.join(given), version=longdancediff.__version__,
               machine=machine(), model=str(a.checkpoint or DEMO_FULL_NAME), baseline=base, settings=settings,
               dances=n, seconds=seconds, seeds=list(range(first, first + n)), song_seeds=[100 + i for i in range(first, first + n)],
               bpm=[s["bpm"] for s in ss], ground_truth="data.toy_dance(beats of song i, seed=i)", bar=BAR,
               boot=a.boot, wall_s={k: r[1] for k, r in runs.items()},
               set_metrics={k: set_metrics(*fe[k], *gtf) for k in settings}, per_dance=per, comparison=comp,
               feature_shift=shift)
    store_result(a.out, res, start, given, __file__)
    print(f"written {a.out}")


class _Serial:
    "A stand-in for a process pool that runs each job at once, in this process."
    def __enter__(self): return self
    def __exit__(self, *exc): return False
    def submit(self, f, *args):
        r = f(*args)
        return type("Done", (), {"result": lambda self: r})()


def report(comp, per, fe, gtf, runs, base, shift=None, first=0):
    print(f"\nmeans per setting (per-dance metrics over the dances; set metrics against the toy ground truth):")
    print(f"  {'setting':18s} " + " ".join(f"{m:>12s}" for m in DANCE_METRICS + SET_METRICS) + f" {'wall s':>8s}")
    for k in runs:
        sm = set_metrics(*fe[k], *gtf)
        print(f"  {k:18s} " + " ".join(f"{np.mean(per[k][m]):12.4f}" for m in DANCE_METRICS)
              + " ".join(f"{sm[m]:12.4f}" for m in SET_METRICS) + f" {runs[k][1]:8.1f}")
    print(f"\npaired relative difference against '{base}': mean [95 % interval]; * = the whole interval within +-{BAR:.0%}")
    for k, r in comp.items():
        cells = [f"{m} {r[m]['rel'] * 100:+.1f} % [{r[m]['rel_lo'] * 100:+.1f}, {r[m]['rel_hi'] * 100:+.1f}]"
                 + ("*" if r["passes_5pct"][m] else "") for m in DANCE_METRICS + SET_METRICS]
        print(f"  {k}:\n    " + "\n    ".join(cells))
        if shift:
            d = np.asarray(shift[k]["k"]); top = np.argsort(-d)[:3]
            print(f"    kinetic features moved from the baseline's dance by: median {np.median(d):.2f}, largest "
                  + ", ".join(f"{d[i]:.1f} (song {first + i})" for i in top)
                  + f"; a dance's own distance from the ground truth's mean: median {np.median(shift[k]['k_norm']):.1f}")


if __name__ == "__main__":
    main()
