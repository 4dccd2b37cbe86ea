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
the feature dimensions that vary in it.

Two bars are computed for every score. The earlier one ("5 % bar", `passes_5pct`): the whole interval within +-5 %.
The restated one (`passes_restated`, `restated_pass`), which a study's plan fixes before it runs: a per-dance score
passes when its paired 95 % interval lies inside +-5 %; a set score (FID_k, FID_g, Dist_k, Dist_g) when its interval
contains 0 (no resolved change) and its point estimate lies inside +-5 %. With `--reseed` the study adds a control: the
baseline itself with new seeds (seed i + 1 000 000 for song i), compared with the baseline like any setting, so that
the report shows how far each score moves by chance alone. Per dance also the glitch rate (the share of frames whose
fastest joint outruns the toy ground truth's 99.9th-percentile frame peak) and, where the dances are made with
`--seam-blend 0` (as the paper preset makes them), the seam ratio (body speed into each chunk's first frame over the
chunk's other frames).

    python benchmarks/experiments/sampler_settings.py --dances 32 --seconds 6 --jobs 2     # about 10 minutes wall on 2 quiet cores
    python benchmarks/experiments/sampler_settings.py --reread benchmarks/results/sampler_settings_256*.json   # stored, restated bar

The result is written to benchmarks/results/sampler_settings.json (with the command, the seeds and the package version).
"""
import argparse, json, shlex, sys, time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np
import torch

import longdancediff
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # benchmarks/: bench_common, the shared helpers
from bench_common import DEMO_FULL, DEMO_FULL_NAME, command_line, machine, run_start, store_result
from longdancediff.files import atomic_path, check_number
from longdancediff.sampling import load_dance_model, generate
from longdancediff.music import music_features, beat_column
from longdancediff.toy_music import synth_music
from longdancediff.data import toy_dance
from longdancediff.metrics import (freezing_rate, beat_align, foot_sliding, prepare_dance, kinetic_features,
                                   geometric_features, fid, diversity, glitch_threshold as _glitch_threshold, glitch_rate,
                                   seam_grid, seam_ratio)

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


DANCE_METRICS = ("freezing", "beat_align", "foot_sliding", "speed", "glitch_rate", "seam_ratio")
SET_METRICS = ("FID_k", "FID_g", "Dist_k", "Dist_g")
BAR = 0.05
RESEED = 1_000_000                     # the reseed control's seed for song i: i + RESEED (no study's song-and-seed pair)
RESTATED_BAR = ("per-dance scores: the paired 95 % interval of the relative difference inside +-5 %; set scores (FID_k, "
                "FID_g, Dist_k, Dist_g): the 95 % interval contains 0 and the point estimate lies inside +-5 %")


def restated_pass(metric: str, v: dict, bar: float = BAR) -> bool:
    """Whether the paired relative difference `v` (`rel`, `rel_lo`, `rel_hi`) of score `metric` passes the restated bar:
    a per-dance score when its whole interval lies inside +-`bar`; a set score (`SET_METRICS`) when its interval
    contains 0 and its point estimate lies inside +-`bar`. An undefined difference (NaN) passes nothing."""
    rel, lo, hi = (float(v[k]) for k in ("rel", "rel_lo", "rel_hi"))
    if not all(np.isfinite((rel, lo, hi))): return False
    if metric in SET_METRICS: return lo <= 0.0 <= hi and -bar < rel < bar
    return -bar < lo and hi < bar


def old_pass(v: dict, bar: float = BAR) -> bool:
    "The earlier bar: the whole interval of the relative difference `v` inside +-`bar`."
    return bool(-bar < v["rel_lo"] and v["rel_hi"] < bar)
OUT = Path(__file__).resolve().parents[1] / "results" / "sampler_settings.json"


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
                checkpoint: Path | None = None, first: int = 0, seed_offset: int = 0,
                seam_blend: int | None = None) -> tuple[list[np.ndarray], float, tuple | None]:
    """Joints `(T, 24, 3)` of one dance per song (seed `first + j + seed_offset` for the j-th song, song `first + j`) at
    setting `name`, the wall seconds, and the dances' chunk grid `(chunk, offset)` where they were made with
    `seam_blend=0` (None otherwise: blended seams cannot be measured). `seam_blend`: None for the model's own. With
    `cache` (a directory), a finished setting is stored there and read back by a later run with the same songs, seeds,
    length, seam blending and model."""
    who = "" if checkpoint is None else Path(checkpoint).stem + "_"
    span = f"{len(feats)}" if first == 0 else f"{first}+{len(feats)}"
    extra = ("" if seed_offset == 0 else f"_seed+{seed_offset}") + ("" if seam_blend is None else f"_sb{seam_blend}")
    f = None if cache is None else \
        Path(cache) / f"{who}{name.replace(' ', '_').replace('/', '-')}_{span}x{seconds:g}s{extra}.npz"
    if f is not None and f.exists():
        z = np.load(f)
        grid = tuple(int(x) for x in z["grid"]) if "grid" in z and len(z["grid"]) else None
        return list(z["joints"]), float(z["wall"]), grid
    torch.set_num_threads(1)
    dm = demo_model(checkpoint)
    t0 = time.perf_counter()
    ds = generate(dm, feats, seconds=seconds, seed=list(range(first + seed_offset, first + seed_offset + len(feats))),
                  seam_blend=seam_blend, **parse_setting(name))
    wall = time.perf_counter() - t0
    try: grid = tuple(seam_grid(ds[0].meta))
    except ValueError: grid = None                                  # seams blended: not measurable
    if f is not None:
        f.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(f) as tmp:
            with open(tmp, "wb") as fh:
                np.savez(fh, joints=np.stack([d.joints for d in ds]), wall=wall, grid=np.array(grid or (), int))
    return [d.joints for d in ds], wall, grid


def mean_speed(j: np.ndarray, fps: float = 60.0) -> float:
    "Mean joint speed of `(T, 24, 3)` in m/s."
    return float(np.linalg.norm(np.diff(j, axis=0), axis=-1).mean() * fps)


def _seam(j: np.ndarray, grid: tuple) -> float:
    try: return float(seam_ratio(j, *grid))
    except ValueError: return float("nan")                          # no seam to measure, or unbounded: passes nothing


def dance_metrics(joints: list, beats: list, glitch_threshold: float | None = None, grid: tuple | None = None) -> dict:
    """Per-dance metrics: lists of one number per dance. The glitch rate where a `glitch_threshold` (m/s) is given, the
    seam ratio where the chunk `grid` `(chunk, offset)` of unblended dances is."""
    out = dict(freezing=[float(freezing_rate(j)) for j in joints],
               beat_align=[beat_align(j, b[b < len(j)]) for j, b in zip(joints, beats)],
               foot_sliding=[float(foot_sliding(j)) for j in joints],
               speed=[mean_speed(j) for j in joints])
    if glitch_threshold is not None: out["glitch_rate"] = [glitch_rate(j, glitch_threshold) for j in joints]
    if grid is not None: out["seam_ratio"] = [_seam(j, grid) for j in joints]
    return out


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


def compare(per: dict, fe: dict, gtf, base: str, boot: int, rng) -> dict:
    """Each run of `per` other than `base` against it: the paired relative difference of every score both have, with the
    earlier bar (`passes_5pct`) and the restated one (`passes_restated`) per score."""
    comp = {}
    for k in per:
        if k == base: continue
        comp[k] = {m: paired_dance(per[base][m], per[k][m]) for m in DANCE_METRICS if m in per[base] and m in per[k]}
        comp[k].update(paired_set(fe[base], fe[k], gtf, boot, rng))
        scores = [m for m in comp[k]]
        comp[k]["passes_5pct"] = {m: old_pass(comp[k][m]) for m in scores}
        comp[k]["passes_restated"] = {m: restated_pass(m, comp[k][m]) for m in scores}
    return comp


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
    ap.add_argument("--reseed", action="store_true", help="add the reseed control: the baseline with new seeds (song i, seed "
                    f"i + {RESEED:_}), compared with the baseline like a setting (how far the scores move by chance)")
    ap.add_argument("--seam-blend", type=int, metavar="FRAMES", help="seam blending of every dance (default: the model's; "
                    "the paper preset's is 0). With 0 the seams are measurable and the seam ratio is scored per dance")
    ap.add_argument("--reread", type=Path, nargs="+", metavar="JSON", help="read stored results of this script under the "
                    "restated bar (which scores pass, which the file lacks) and print them; runs no study")
    a = ap.parse_args(argv)
    if a.reread:
        for f in a.reread:
            if not f.is_file(): ap.error(f"--reread {f}: no such file")
        print_reread([reread(f) for f in a.reread])
        return
    start = run_start()
    names = [a.baseline] + [k.strip() for k in a.settings.split(",") if k.strip() and k.strip() != a.baseline]
    try: settings = {k: parse_setting(k) for k in names}
    except ValueError as e: ap.error(str(e))
    n = check_number("--dances", a.dances, 8, 1000, integer=True)     # fewer make the bootstrap degenerate
    seconds = check_number("--seconds", a.seconds, 2, 120)
    first = check_number("--first", a.first, 0, 10**6, integer=True)
    c = demo_model(a.checkpoint).config
    seam_blend = None if a.seam_blend is None else check_number("--seam-blend", a.seam_blend, 0, c.future_len, integer=True)
    control = f"{a.baseline} reseeded" if a.reseed else None
    runs_todo = {k: (k, 0) for k in settings}                       # run name -> (setting, seed offset)
    if control: runs_todo[control] = (a.baseline, RESEED)
    jobs = check_number("--jobs", a.jobs, 1, len(runs_todo), integer=True)
    torch.set_num_threads(1)
    print(f"[machine] {machine()}; one torch thread per setting, {jobs} job(s)", flush=True)
    from longdancediff.model import fast_bf16
    if not fast_bf16("cpu") and any(v["precision"] == "bf16" for v in settings.values()):
        print("NOTE: this CPU has no bfloat16 units: the bf16 settings run emulated (slowly), and the default here is "
              "fp32, not bf16; a study planned for a CPU with bfloat16 units does not run here as planned", flush=True)
    t0 = time.perf_counter()
    ss = songs(n, seconds, c.feature_set, first)
    feats, beats = [s["feats"] for s in ss], [s["beats"] for s in ss]
    frames = int(round(seconds * c.fps))
    gt = [toy_dance(np.flatnonzero(s["feats"][:, beat_column(c.feature_set)] > 0.5) / c.fps, frames, seed=first + i).joints
          for i, s in enumerate(ss)]
    thr = _glitch_threshold(gt)
    print(f"{n} songs and their toy ground truth in {time.perf_counter() - t0:.1f} s; glitch threshold {thr:.2f} m/s "
          "(the ground truth's 99.9th-percentile frame peak)", flush=True)
    with ProcessPoolExecutor(jobs) if jobs > 1 else _Serial() as pool:
        futs = {k: pool.submit(run_setting, name, feats, seconds, a.cache, a.checkpoint, first, off, seam_blend)
                for k, (name, off) in runs_todo.items()}
        runs = {}
        for k, f in futs.items():
            runs[k] = f.result(); print(f"  {k}: {n} dances of {seconds:g} s in {runs[k][1]:.1f} s", flush=True)
    per = {k: dance_metrics(r[0], beats, thr, r[2]) for k, r in runs.items()}
    fe = {k: features(r[0], frames) for k, r in runs.items()}
    gtf = features(gt, frames)
    base = a.baseline
    comp = compare(per, fe, gtf, base, a.boot, np.random.default_rng(0))
    shift = {k: feature_shift(fe[base], fe[k], gtf) for k in runs if k != base}
    report(comp, per, fe, gtf, runs, base, shift, first, control)
    given = list(sys.argv[1:] if argv is None else argv)
    for i in range(len(given) - 1, -1, -1):                 # the cache directory changes no number: leave it out
        if given[i] == "--cache": del given[i:i + 2]
        elif given[i].startswith("--cache="): del given[i]
    res = dict(command=command_line(given, __file__), version=longdancediff.__version__,
               machine=machine(), model=str(a.checkpoint or DEMO_FULL_NAME), baseline=base, settings=settings,
               dances=n, seconds=seconds, seeds=list(range(first, first + n)), song_seeds=[100 + i for i in range(first, first + n)],
               bpm=[s["bpm"] for s in ss], ground_truth="data.toy_dance(beats of song i, seed=i)", bar=BAR,
               bar_rule=RESTATED_BAR, control=control, control_seeds=None if not control else
               list(range(first + RESEED, first + RESEED + n)), seam_blend=c.seam_blend if seam_blend is None else seam_blend,
               glitch_threshold=thr, boot=a.boot, wall_s={k: r[1] for k, r in runs.items()},
               set_metrics={k: set_metrics(*fe[k], *gtf) for k in runs}, per_dance=per, comparison=comp,
               feature_shift=shift)
    store_result(a.out, res, start, given, __file__)
    print(f"written {a.out}")


def reread(path: Path) -> dict:
    """A stored result of this script read under the restated bar: per compared setting, the verdict of every score it
    has (`restated_pass`), the scores of `DANCE_METRICS` + `SET_METRICS` it lacks, its wall time over the baseline's (on
    the study's machine), and whether it is the reseed control. Also whether the study had a reseed control at all."""
    r = json.loads(Path(path).read_text())
    rows = {}
    for k, c in r["comparison"].items():
        scores = [m for m in DANCE_METRICS + SET_METRICS if m in c]
        verdict = {m: restated_pass(m, c[m]) for m in scores}
        wall = r.get("wall_s", {})
        rows[k] = dict(verdict=verdict, passes=all(verdict.values()), failed=[m for m, ok in verdict.items() if not ok],
                       lacks=[m for m in DANCE_METRICS + SET_METRICS if m not in c], old_bar=all(old_pass(c[m]) for m in scores),
                       time_ratio=(wall[k] / wall[r["baseline"]]) if k in wall and r["baseline"] in wall else None,
                       control=k == r.get("control"), scores={m: (c[m]["rel"], c[m]["rel_lo"], c[m]["rel_hi"]) for m in scores})
    return dict(file=Path(path).name, baseline=r["baseline"], dances=r["dances"], seconds=r["seconds"],
                seeds=(r["seeds"][0], r["seeds"][-1]), machine=r.get("machine", ""), control=r.get("control"),
                planned_bar=r.get("bar_rule"), rows=rows)


def print_reread(readings: list) -> None:
    print(f"the restated bar: {RESTATED_BAR}; * = passes; ! = fails")
    for rd in readings:
        print(f"\n{rd['file']}: {rd['dances']} dances of {rd['seconds']:g} s, songs and seeds {rd['seeds'][0]}..{rd['seeds'][1]}, "
              f"against {rd['baseline']!r}; " + ("its plan fixed the restated bar" if rd["planned_bar"] else
              "planned with the earlier bar (the whole interval inside +-5 %): a re-reading, not a decision")
              + ("" if rd["control"] else "; no reseed control"))
        for k, row in rd["rows"].items():
            cells = [f"{m} {v[0] * 100:+.1f} [{v[1] * 100:+.1f}, {v[2] * 100:+.1f}]" + ("*" if row["verdict"][m] else "!")
                     for m, v in row["scores"].items()]
            t = "" if row["time_ratio"] is None else f", {row['time_ratio']:.2f} of the baseline's time"
            what = "reseed control" if row["control"] else ("PASSES" if row["passes"] else "fails on " + ", ".join(row["failed"]))
            print(f"  {k}{t}: {what} (earlier bar: {'passed' if row['old_bar'] else 'failed'}); lacks "
                  + (", ".join(row["lacks"]) or "nothing"))
            print("    " + "; ".join(cells))


class _Serial:
    "A stand-in for a process pool that runs each job at once, in this process."
    def __enter__(self): return self
    def __exit__(self, *exc): return False
    def submit(self, f, *args):
        r = f(*args)
        return type("Done", (), {"result": lambda self: r})()


def report(comp, per, fe, gtf, runs, base, shift=None, first=0, control=None):
    dm = [m for m in DANCE_METRICS if m in per[base]]
    print(f"\nmeans per setting (per-dance metrics over the dances; set metrics against the toy ground truth):")
    print(f"  {'setting':24s} " + " ".join(f"{m:>12s}" for m in dm + list(SET_METRICS)) + f" {'wall s':>8s}")
    for k in runs:
        sm = set_metrics(*fe[k], *gtf)
        print(f"  {k:24s} " + " ".join(f"{np.nanmean(per[k][m]):12.4f}" for m in dm)
              + " ".join(f"{sm[m]:12.4f}" for m in SET_METRICS) + f" {runs[k][1]:8.1f}")
    print(f"\npaired relative difference against '{base}': mean [95 % interval]; * = passes the restated bar "
          f"({RESTATED_BAR}); ! = fails it; (5 %) = the whole interval within +-{BAR:.0%} (the earlier bar)")
    for k, r in comp.items():
        scores = [m for m in DANCE_METRICS + SET_METRICS if m in r]
        cells = [f"{m} {r[m]['rel'] * 100:+.1f} % [{r[m]['rel_lo'] * 100:+.1f}, {r[m]['rel_hi'] * 100:+.1f}]"
                 + ("*" if r["passes_restated"][m] else "!") + (" (5 %)" if r["passes_5pct"][m] else "") for m in scores]
        what = ("the reseed control: the baseline with new seeds, how far the scores move by chance" if k == control else
                "passes the restated bar" if all(r["passes_restated"].values()) else
                "fails the restated bar on " + ", ".join(m for m in scores if not r["passes_restated"][m]))
        print(f"  {k}: {what}\n    " + "\n    ".join(cells))
        if shift:
            d = np.asarray(shift[k]["k"]); top = np.argsort(-d)[:3]
            print(f"    kinetic features moved from the baseline's dance by: median {np.median(d):.2f}, largest "
                  + ", ".join(f"{d[i]:.1f} (song {first + i})" for i in top)
                  + f"; a dance's own distance from the ground truth's mean: median {np.median(shift[k]['k_norm']):.1f}")


if __name__ == "__main__":
    main()
