#!/usr/bin/env python
"""Table 2 of the paper in the toy world, with seeds: the ablation of motion perceptual losses (M), the GTM layer (G),
the shared past/future embedding (S) and the MI term (I).

Every row of Table 2 (none; M; M+S; M+G; M+G+S; M+G+S+I), and the full model with the MI term in eq. 6's printed
form (M+G+S+I(vsd); the presets use the code-MI estimator, notebook 07_mi), is trained with `train()` at the toy preset at several
seeds (the seed sets the initial weights, the order of the training windows and the sampling noise); every model then
dances LONG dances (60 s by default: freezing shows in long auto-regressive generation) to the test-split music,
seeded with the first `past_len` frames of the ground-truth test dance (`keep_seed=True`), and is scored against the
test split's ground truth: FID_k, FID_g, Dist_k, Dist_g, Beat Align, Freezing, PFC, foot sliding, and two cheap
extras that show a dancer running down: the freezing rate of the last third of each dance (FreezeLate), the share of
1 s windows moving under a quarter of the ground truth's median (LowMotion), and its mean joint speed in the last third
relative to the ground truth's (SpeedLate, 1 = as lively as the data), and `evaluate`'s motion against the ground
truth (speed ratio, glitch rate, the seam ratio of the toy preset's unblended seams, foot-sliding ratio). Every model
also dances without sampling noise (x_T = 0, deterministic DDIM: a deterministic auto-regressive regressor, rows marked
"(no noise)").

Printed: per metric and row the mean over seeds with a 95 % t-interval; for every step the paper claims, the paired
difference (same seed, switch on minus off) with its 95 % t-interval, how many seeds agree in sign, and a verdict
("holds": the interval excludes 0 in the claimed direction, "opposite": it excludes 0 the other way, "not resolved");
the wall time per row. Written to OUT: ablation.json (everything: per-seed values, config, command, budget) and
ablation.png (each metric per row, seeds as dots, mean and interval).

    python benchmarks/experiments/ablation.py --quick       # small version, not evidence: 12 models of 40 steps, about 2 min on one core
    python benchmarks/experiments/ablation.py --jobs 2 --out benchmarks/results/ablation
        # the full budget: 7 rows x 5 seeds, 300 steps, 48 toy dances (6 test), 2 dances of 60 s per test dance;
        # one model (train, dance, noise-free dance, score) takes about 65-75 s on an idle core, so about 20 min
        # with --jobs 2 on two idle cores (two to four times that on a busy machine)
    python benchmarks/experiments/ablation.py --jobs 2 --seeds 5 --steps 1000                         # a longer budget
    python benchmarks/experiments/ablation.py --from-json benchmarks/results/ablation/ablation.json     # statistics again, no training
"""
import argparse, json, math, os, platform, shlex, sys, time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # benchmarks/: bench_common, the shared helpers
from bench_common import code_version, cpu_name, run_start, store_result


def torch_version():
    import torch
    return torch.__version__


ROWS = [  # name, switches; Table 2 of the paper from top to bottom
    ("none", dict(M=False, G=False, S=False, I=False)),
    ("M", dict(M=True, G=False, S=False, I=False)),
    ("M+S", dict(M=True, G=False, S=True, I=False)),
    ("M+G", dict(M=True, G=True, S=False, I=False)),
    ("M+G+S", dict(M=True, G=True, S=True, I=False)),
    ("M+G+S+I", dict(M=True, G=True, S=True, I=True)),
]
# Not a row of the paper's table: the full model with the MI term as eq. 6 prints it (07_mi's "vsd" form) instead of
# the code-MI estimator the presets use, so that the harness compares the two readings.
# And the full model with attention='prefix' (05_model: music and past attend only to each other, so that sampling keeps
# their states exactly), to measure what that change costs the dances.
VARIANTS = [("M+G+S+I(vsd)", dict(M=True, G=True, S=True, I=True, mi_form="vsd")),
            ("M+G+S+I(prefix)", dict(M=True, G=True, S=True, I=True, attention="prefix"))]
HARNESS_ROWS = ROWS + VARIANTS
PAPER = {  # Table 2 (AIST++ test set); Freezing as a fraction
    "none":    dict(FID_k=35.6, FID_g=15.03, Dist_k=6.11, Dist_g=5.01, BeatAlign=0.229, Freezing=0.305),
    "M":       dict(FID_k=28.13, FID_g=11.35, Dist_k=8.09, Dist_g=5.78, BeatAlign=0.229, Freezing=0.266),
    "M+S":     dict(FID_k=23.43, FID_g=12.69, Dist_k=8.18, Dist_g=6.03, BeatAlign=0.233, Freezing=0.281),
    "M+G":     dict(FID_k=23.58, FID_g=9.22, Dist_k=7.10, Dist_g=6.17, BeatAlign=0.232, Freezing=0.277),
    "M+G+S":   dict(FID_k=24.32, FID_g=11.75, Dist_k=8.89, Dist_g=6.20, BeatAlign=0.235, Freezing=0.275),
    "M+G+S+I": dict(FID_k=27.35, FID_g=12.78, Dist_k=12.01, Dist_g=7.29, BeatAlign=0.265, Freezing=0.242),
}
KEYS = ("FID_k", "FID_g", "Dist_k", "Dist_g", "BeatAlign", "Freezing")            # the paper's columns
MOTION = ("SpeedRatio", "GlitchRate", "SeamRatio", "FootSlidingRatio")   # `evaluate`'s motion against the data
METRICS = KEYS + ("PFC", "FootSliding", "FreezeLate", "LowMotion", "SpeedLate") + MOTION  # what the harness reports
BETTER = dict(FID_k=-1, FID_g=-1, Dist_k=+1, Dist_g=+1, BeatAlign=+1, Freezing=-1, PFC=-1, FootSliding=-1,
              FreezeLate=-1, LowMotion=-1, SpeedLate=0, SpeedRatio=0, GlitchRate=-1, SeamRatio=0,
              FootSlidingRatio=-1)                                               # 0: 1 is best
ONE_IS_BEST = dict(SpeedLate="1 = as lively as the data", SpeedRatio="1 = the data's speed",
                   SeamRatio="1 = seams move like the rest")
# The paper's claims, each as (switch, row with it, row without it, metric, claimed sign of on - off).
CLAIMS = [
    ("I", "M+G+S+I", "M+G+S", "Dist_k", +1), ("I", "M+G+S+I", "M+G+S", "Freezing", -1),
    ("I", "M+G+S+I", "M+G+S", "LowMotion", -1),
    ("S", "M+S", "M", "Freezing", -1), ("S", "M+G+S", "M+G", "Freezing", -1),
    ("S", "M+S", "M", "LowMotion", -1), ("S", "M+G+S", "M+G", "LowMotion", -1),
    ("S", "M+S", "M", "FID_k", -1), ("S", "M+G+S", "M+G", "FID_k", -1),
    ("G", "M+G", "M", "PFC", -1), ("G", "M+G", "M", "FootSliding", -1),
    ("G", "M+G", "M", "FID_k", -1), ("G", "M+G", "M", "FID_g", -1),
    ("G", "M+G+S", "M+S", "PFC", -1), ("G", "M+G+S", "M+S", "FootSliding", -1),
    ("M", "M", "none", "PFC", -1), ("M", "M", "none", "FootSliding", -1),
    ("M", "M", "none", "FID_k", -1), ("M", "M", "none", "FID_g", -1), ("M", "M", "none", "Freezing", -1),
    ("I(vsd)", "M+G+S+I(vsd)", "M+G+S", "Dist_k", +1), ("I(vsd)", "M+G+S+I(vsd)", "M+G+S", "Freezing", -1),
    ("I(vsd)", "M+G+S+I(vsd)", "M+G+S", "LowMotion", -1),
]
# Not claims: does attention='prefix' change the scores of the full model? (sign 0: either way would be news)
CLAIMS += [("prefix", "M+G+S+I(prefix)", "M+G+S+I", k, 0) for k in METRICS]
NF = " (no noise)"   # suffix of a row's model sampled without noise (x_T = 0, DDIM with eta 0): a deterministic regressor
# Does sampling noise keep a dancer moving? (row with noise, the same model without, metric, claimed sign)
NOISE_CLAIMS = [("noise", r, r + NF, k, -1) for r, _ in HARNESS_ROWS for k in ("LowMotion", "FreezeLate")]
SMALL = "small version, not evidence"


def all_claims(rows):
    "The claims for the rows run: the paper's, the same on the noise-free models, and the noise claims."
    return CLAIMS + [(f"{sw}{NF}", a + NF, b + NF, k, sg) for sw, a, b, k, sg in CLAIMS] + NOISE_CLAIMS


def parse_set(items):
    out = {}
    for it in items or []:
        k, sep, v = it.partition("=")
        if not sep or not k: raise SystemExit(f"--set {it!r}: expected KEY=VALUE")
        try: out[k] = json.loads(v)
        except json.JSONDecodeError: out[k] = v
    return out


# ---------------------------------------------------------------------------------------------------------- statistics
def t_interval(xs, level: float = 0.95):
    """Mean and the `level` t-interval `(mean, lo, hi)` of the numbers `xs` (`evaluate.mean_interval`; lo = hi = None
    for fewer than 2, all None for none)."""
    from longdancediff.evaluate import mean_interval
    m, h = mean_interval(xs, level)
    if math.isnan(m): return None, None, None
    return (m, None, None) if math.isnan(h) else (m, m - h, m + h)


def verdict(lo, hi, sign: int) -> str:
    """'holds' when the interval [lo, hi] of on - off excludes 0 on the claimed side `sign`, 'opposite' when it
    excludes 0 on the other, 'not resolved' otherwise (or without an interval). With no claimed side (`sign` 0):
    'differs' when the interval excludes 0, else 'no difference resolved'."""
    if lo is None or hi is None: return "not resolved"
    if sign == 0: return "differs" if lo > 0 or hi < 0 else "no difference resolved"
    if sign * lo > 0 and sign * hi > 0: return "holds"
    if sign * lo < 0 and sign * hi < 0: return "opposite"
    return "not resolved"


def summarize(per_seed: dict) -> dict:
    """`per_seed[row][seed] = {metric: value}` -> `{row: {metric: [mean, lo, hi]}}`."""
    out = {}
    for row, by_seed in per_seed.items():
        out[row] = {k: list(t_interval([v.get(k) for v in by_seed.values()])) for k in METRICS}
    return out


def paired(per_seed: dict, claims=CLAIMS) -> list:
    """For every claim whose two rows were run: the seed-paired differences on - off, their mean and 95 % interval,
    how many seeds agree with the claimed sign, and the verdict."""
    out = []
    for switch, on, off, key, sign in claims:
        if on not in per_seed or off not in per_seed: continue
        seeds = sorted(set(per_seed[on]) & set(per_seed[off]), key=int)
        d = [per_seed[on][s][key] - per_seed[off][s][key] for s in seeds
             if per_seed[on][s].get(key) is not None and per_seed[off][s].get(key) is not None]
        m, lo, hi = t_interval(d)
        out.append(dict(switch=switch, on=on, off=off, metric=key, claimed=sign, diffs=d, mean=m, lo=lo, hi=hi,
                        agree=sum(1 for v in d if (sign or 1) * v > 0), n=len(d), verdict=verdict(lo, hi, sign)))
    return out


# --------------------------------------------------------------------------------------------------------- one model
def test_set(root, config, cache_dir):
    """Ground-truth test dances (joints), their seed motions (first past_len frames), the music beats for Beat Align
    (the toy dataset's true beat frames from toy_info.json; otherwise the 438-d features, whose column 53 is the beat)
    and the music paths."""
    import numpy as np
    from longdancediff.aist import AISTPP
    from longdancediff.music import music_features
    from longdancediff.sampling import Dance
    seqs = AISTPP(root, "test").sequences
    if len(seqs) < 2: raise SystemExit(f"{root}: the test split has {len(seqs)} dance(s); need >= 2 (make a larger toy set)")
    info = json.loads((Path(root) / "toy_info.json").read_text()) if (Path(root) / "toy_info.json").exists() else None
    gt, seeds, music, paths = [], [], [], []
    for s in seqs:
        mo = s.load_motion()
        d = Dance(mo.poses, mo.trans, fps=mo.fps)
        gt.append(d.joints); seeds.append(Dance(mo.poses[:config.past_len], mo.trans[:config.past_len], fps=mo.fps))
        if info is not None: music.append(np.round(np.asarray(info["music"][s.music_id]["beats"]) * mo.fps).astype(int))
        else: music.append(music_features(s.music_path, feature_set="paper", cache_dir=cache_dir))
        paths.append(s.music_path)
    return gt, seeds, music, paths


def mean_speed(j, fps: float = 60.0) -> float:
    "Mean joint speed (m/s) of joints `(T, 24, 3)`."
    import numpy as np
    return float(np.linalg.norm(np.diff(j, axis=0), axis=-1).mean() * fps)


def late_part(j, frac: float = 1 / 3):
    "The last `frac` of a dance `(T, ...)`, at least 60 frames (one freezing window)."
    return j[-max(60, int(len(j) * frac)):]


def score(pred, gt, music, n_frames: int, norm_eps: float, meta=None) -> dict:
    """The harness's metrics of generated dances `pred` `[(T, 24, 3)]` (T >= n_frames) against `gt`, each with its
    beats in `music`: `evaluate`'s columns over the first `n_frames`, plus FreezeLate (the freezing rate of the last
    third), LowMotion (the share of 1 s windows after the seed's whose pose change is under a quarter of the ground
    truth's median) and SpeedLate (mean joint speed of the last third over the ground truth's)."""
    import warnings
    import numpy as np
    from longdancediff.evaluate import evaluate
    from longdancediff.metrics import freezing_rate
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")               # constant feature dimensions of a small toy test set
        m = evaluate(pred, gt, music=music, n_frames=n_frames, allow_short=True, norm_eps=norm_eps, meta=meta)
    from longdancediff.metrics import freeze_stats
    late = [late_part(p[:n_frames]) for p in pred]
    gt_speed = np.mean([mean_speed(late_part(g[:n_frames])) for g in gt])
    gt_pose = np.median(np.concatenate([freeze_stats(g[:n_frames])[0] for g in gt]))
    low = np.concatenate([freeze_stats(p[:n_frames])[0][1:] for p in pred]) < 0.25 * gt_pose   # after the seed's window
    out = {k: m.get(k) for k in ("FID_k", "FID_g", "Dist_k", "Dist_g", "BeatAlign", "Freezing", "PFC", "FootSliding")
           + MOTION}
    out["FreezeLate"] = float(np.mean(np.concatenate([freezing_rate(p, per_window=True) for p in late])))
    out["LowMotion"] = float(low.mean()) if len(low) else None
    out["SpeedLate"] = float(np.mean([mean_speed(p) for p in late]) / gt_speed)
    return out


def run_one(task: dict) -> dict:
    """Train one row at one seed, dance the test set and score it (runs in a worker process, one torch thread)."""
    import numpy as np, torch
    torch.set_num_threads(task["threads"])
    from longdancediff.model import Config
    from longdancediff.train import train
    from longdancediff.sampling import load_dance_model, generate
    t0 = time.perf_counter()
    cfg = Config.from_preset("toy", **task["config"]).replace(seed=task["seed"], **dict(HARNESS_ROWS)[task["row"]])
    run = Path(task["run_dir"])
    res = train(cfg, task["data"], run, progress=False, cache_dir=task["cache"])
    t_train = time.perf_counter() - t0
    dm = load_dance_model(run)
    gt, seeds, music, paths = test_set(task["data"], cfg, task["cache"])
    n, k = task["n_frames"], task["samples"]
    music_l = [p for p in paths for _ in range(k)]
    dances = generate(dm, music_l, seconds=n / cfg.fps, seed_motion=[sd for sd in seeds for _ in range(k)],
                      keep_seed=True, steps=task["sample_steps"], cache_dir=task["cache"],
                      seed=[task["seed"] * 100_000 + 100 * i + j for i in range(len(paths)) for j in range(k)])
    pred = [d.joints for d in dances]
    m = score(pred, gt, [b for b in music for _ in range(k)], n, task["norm_eps"], meta=[d.meta for d in dances])
    t_gen = time.perf_counter() - t0 - t_train
    m_nf = None
    if task.get("noise_free"):      # the same model, sampled without noise: x_T = 0 and DDIM (eta 0), deterministic
        import longdancediff.sampling as sampling
        drawn = sampling._noise
        sampling._noise = lambda gens, shape, device: torch.zeros((len(gens), *shape), device=device)
        try: dances0 = generate(dm, list(paths), seconds=n / cfg.fps, seed_motion=list(seeds), keep_seed=True,
                                steps=task["sample_steps"], cache_dir=task["cache"], seed=0)
        finally: sampling._noise = drawn
        m_nf = score([d.joints for d in dances0], gt, music, n, task["norm_eps"], meta=[d.meta for d in dances0])
    t_nf = time.perf_counter() - t0 - t_train - t_gen
    if not task.get("keep_runs"):            # the JSON keeps every number; the run directories would only pile up
        import shutil
        shutil.rmtree(run, ignore_errors=True)
    return dict(row=task["row"], seed=task["seed"], metrics=m, metrics_nf=m_nf, train_s=t_train, gen_s=t_gen, noise_free_s=t_nf,
                total_s=time.perf_counter() - t0, final_loss=res.history[-1]["loss"] if res.history else None)


# ------------------------------------------------------------------------------------------------------------ output
def fmt(k, v):
    if v is None or (isinstance(v, float) and not math.isfinite(v)): return "-"
    if k in ("Freezing", "FreezeLate", "GlitchRate"): return f"{100 * v:.1f}%"
    if abs(v) >= 1e4: return f"{v:.2e}"
    return f"{v:.3f}" if k in ("BeatAlign", "SpeedLate", "SpeedRatio") else f"{v:.2f}"


def fmt_ci(k, t):
    m, lo, hi = t
    if m is None: return "-"
    return fmt(k, m) if lo is None else f"{fmt(k, m)} [{fmt(k, lo)}, {fmt(k, hi)}]"


def report(result: dict) -> str:
    "The printed tables of a result (the dict written to ablation.json)."
    lines, b = [], result["budget"]
    tag = f"  ({result.get('label') or (SMALL if result['small'] else 'full budget')})"
    lines.append(f"Table 2, toy world: {b['seeds']} seeds, {b['steps']} steps a row, {b['n_test']} test dances x "
                 f"{b['samples']} samples of {b['seconds']:g} s{tag}")
    lines.append("mean over seeds [95 % t-interval]")
    rows = result["rows"]
    for k in METRICS:                       # a result stored before a measure was added does not have it
        if all(k in result["summary"][r] for r in rows):
            lines.append(f"  {k:11s} " + " | ".join(f"{r}: {fmt_ci(k, result['summary'][r][k])}" for r in rows))
    lines.append("paper (AIST++): " + "; ".join(f"{r} Dist_k {PAPER[r]['Dist_k']} Freezing {100 * PAPER[r]['Freezing']:.1f}%"
                                                for r in rows if r in PAPER))
    lines.append("paired comparisons (same seed; on - off, mean [95 % t-interval], seeds agreeing with the claim):")
    for c in result["paired"]:
        ci = "-" if c["lo"] is None else f"[{c['lo']:+.4g}, {c['hi']:+.4g}]"
        claim, seeds = ((f"claimed {'up' if c['claimed'] > 0 else 'down'}", "agree") if c["claimed"] else
                        ("no direction claimed", "higher"))
        lines.append(f"  {c['switch']}: {c['on']} vs {c['off']}, {c['metric']} {claim}: "
                     f"diff {c['mean']:+.4g} {ci}  {c['agree']}/{c['n']} {seeds}  -> {c['verdict']}")
    lines.append("wall time per row (all seeds, train + generate + score): " +
                 ", ".join(f"{r} {v:.0f} s" for r, v in result["wall_s"].items()) +
                 f"; whole run {result['elapsed_s']:.0f} s with --jobs {b['jobs']}")
    if result["small"]: lines.append(f"({SMALL})")
    return "\n".join(lines)


def figure(result: dict, path):
    "Each metric per row: seeds as dots, mean and 95 % interval as a bar; written to `path` (PNG)."
    from matplotlib.figure import Figure        # no pyplot: the caller's backend (a notebook's) stays as it is
    from longdancediff.files import atomic_path
    rows = result["rows"]
    fig = Figure(figsize=(17, 9.6))
    axes = fig.subplots(3, 5)
    for ax, k in zip(axes.ravel(), METRICS):
        for i, r in enumerate(rows):
            m, lo, hi = result["summary"][r][k]
            vals = [v["metrics"][k] for v in result["per_seed"][r].values() if v["metrics"].get(k) is not None]
            ax.scatter([i] * len(vals), vals, s=12, color="0.6", zorder=2)
            if m is None: continue
            ax.errorbar([i], [m], yerr=None if lo is None else [[m - lo], [hi - m]], fmt="o", capsize=4, zorder=3,
                        color="C1" if r.endswith(NF) else "C0")
        arrow = {-1: " (lower is better)", 1: " (higher is better)"}.get(BETTER[k], f" ({ONE_IS_BEST.get(k)})")
        ax.set_title(k + arrow, fontsize=9)
        ax.set_xticks(range(len(rows))); ax.set_xticklabels([r.replace(NF, " x0") for r in rows], rotation=60, fontsize=7)
        seen = [v["metrics"][k] for r in rows for v in result["per_seed"][r].values() if v["metrics"].get(k) is not None]
        if seen and min(seen) > 0 and max(seen) / min(seen) > 30:        # one row far off: a log axis keeps the rest legible
            ax.set_yscale("log"); ax.set_title(k + arrow + ", log scale", fontsize=9)
    b = result["budget"]
    fig.suptitle(f"Table 2 in the toy world: {b['seeds']} seeds, {b['steps']} steps, {b['seconds']:g} s dances; "
                 f"mean and 95 % t-interval{' - ' + SMALL if result['small'] else ''}", fontsize=10)
    for ax in axes.ravel()[len(METRICS):]: ax.axis("off")
    fig.tight_layout()
    with atomic_path(path) as tmp: fig.savefig(tmp, format="png", dpi=80)


def write_json(result: dict, path, start: dict | None, argv=None):
    "Store `result` through the benchmarks' one writer (`start`: the code as the run began; None: a new reading of a stored run)."
    store_result(path, result, start, argv, __file__)


# ---------------------------------------------------------------------------------------------------------------- main
def build_parser():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help=f"{SMALL}: 16 toy dances, 2 seeds, 40 steps, 20 s dances")
    ap.add_argument("--out", default="runs/ablation", help="output directory (ablation.json, ablation.png, runs/)")
    ap.add_argument("--data", help="dataset directory (default: a cached toy dataset with dances as long as --seconds)")
    ap.add_argument("--n-dances", type=int, help="toy dataset size (default 48: 6 test dances; 16 with --quick)")
    ap.add_argument("--steps", type=int, help="training steps per model (default: the toy preset's; 40 with --quick)")
    ap.add_argument("--seeds", type=int, help="seeds per row, 0..N-1 (default 5; 2 with --quick)")
    ap.add_argument("--seconds", type=float, help="length of every generated dance (default 60; 20 with --quick)")
    ap.add_argument("--samples", type=int, help="generated dances per test dance (default 2; 1 with --quick)")
    ap.add_argument("--sample-steps", type=int, help="DDIM steps per chunk (default: the config's)")
    ap.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a Config field for every row")
    ap.add_argument("--rows", nargs="+", choices=[r for r, _ in HARNESS_ROWS], help="only these rows")
    ap.add_argument("--jobs", type=int, default=1, help="models trained at once, one process each (default 1)")
    ap.add_argument("--threads", type=int, default=1, help="torch threads per process (default 1)")
    ap.add_argument("--norm-eps", type=float, default=0.01, help="FID/Dist normalization epsilon (default 0.01: a small "
                    "toy test set has near-constant feature dimensions; see 13_reproduce)")
    ap.add_argument("--no-noise-free", dest="noise_free", action="store_false",
                    help="skip the noise-free sampling of every model (rows 'ROW (no noise)', 'x0' in the figure)")
    ap.add_argument("--from-json", metavar="PATH", help="recompute the statistics, table and figure of a stored "
                    "ablation.json (written beside it, or to --out) without training")
    ap.add_argument("--keep-runs", action="store_true", help="keep every model's run directory (checkpoint, log) under OUT/runs")
    return ap


def main(argv=None):
    args = build_parser().parse_args(argv)
    if args.from_json:                 # recompute the statistics of a stored run; nothing is trained
        src = Path(args.from_json)
        result = reanalyze(json.loads(src.read_text()))
        out = Path(args.out) if args.out != build_parser().get_default("out") else src.parent
        write_json(result, out / "ablation.json", None, argv); figure(result, out / "ablation.png")
        print(report(result)); print(f"wrote {out / 'ablation.json'} and {out / 'ablation.png'}")
        return result
    start = run_start()                # the code as the run begins: what the stored result names
    from longdancediff.files import check_number
    from longdancediff.model import Config
    from longdancediff.toy import toy_data_dir
    from longdancediff.train import default_cache_dir
    q = args.quick
    seconds = check_number("--seconds", args.seconds if args.seconds is not None else (20.0 if q else 60.0), 1, 3600)
    n_dances = check_number("--n-dances", args.n_dances or (16 if q else 48), 8, 10_000, integer=True)
    steps = check_number("--steps", args.steps or (40 if q else Config.from_preset("toy").steps), 1, 10**7, integer=True)
    n_seeds = check_number("--seeds", args.seeds or (2 if q else 5), 1, 1000, integer=True)
    samples = check_number("--samples", args.samples or (1 if q else 2), 1, 1000, integer=True)
    jobs = check_number("--jobs", args.jobs, 1, 64, integer=True)
    threads = check_number("--threads", args.threads, 1, 256, integer=True)
    overrides = dict(steps=steps, log_every=max(1, steps // 10), val_every=steps, ckpt_every=steps, **parse_set(args.set))
    try: base = Config.from_preset("toy", **overrides)
    except (TypeError, ValueError) as e: raise SystemExit(f"--set: {e}")
    sample_steps = args.sample_steps if args.sample_steps is not None else base.sample_steps
    small = bool(q)
    out = Path(args.out); out.mkdir(parents=True, exist_ok=True)
    cache = str(default_cache_dir())
    root = Path(args.data) if args.data else toy_data_dir(n=n_dances, seconds=seconds, seed=0)
    gt, _, _, _ = test_set(root, base, cache)
    n_frames = int(round(seconds * base.fps))
    if min(len(g) for g in gt) < n_frames:
        raise SystemExit(f"{root}: its shortest test dance has {min(len(g) for g in gt)} frames; --seconds {seconds:g} needs "
                         f"{n_frames} (use a dataset of dances at least that long)")
    rows = [r for r, _ in HARNESS_ROWS if not args.rows or r in args.rows]
    tasks = [dict(row=r, seed=s, config=overrides, data=str(root), cache=cache, n_frames=n_frames, samples=samples,
                  sample_steps=sample_steps, threads=threads, norm_eps=args.norm_eps, keep_runs=args.keep_runs,
                  noise_free=args.noise_free,
                  run_dir=str(out / "runs" / f"{r.replace('+', '_')}-seed{s}"))
             for s in range(n_seeds) for r in rows]            # seed-major: a cut-short run still has whole seeds
    print(f"data {root}: {len(gt)} test dances; {len(rows)} rows x {n_seeds} seeds, {steps} steps each, {samples} "
          f"samples per test dance of {seconds:g} s, DDIM steps {sample_steps}, --jobs {jobs}" +
          (f"  [{SMALL}]" if small else ""), flush=True)
    t0 = time.perf_counter()
    done = []
    if jobs == 1:
        for t in tasks:
            done.append(run_one(t)); _progress(done[-1], len(done), len(tasks), t0)
    else:
        import multiprocessing as mp
        env = {k: os.environ.get(k) for k in ("OMP_NUM_THREADS", "MKL_NUM_THREADS")}
        os.environ.update(OMP_NUM_THREADS=str(threads), MKL_NUM_THREADS=str(threads))
        with mp.get_context("spawn").Pool(jobs, maxtasksperchild=1) as pool:
            for r in pool.imap_unordered(run_one, tasks):
                done.append(r); _progress(r, len(done), len(tasks), t0)
        for k, v in env.items():
            if v is None: os.environ.pop(k, None)
            else: os.environ[k] = v
    elapsed = time.perf_counter() - t0
    names = rows + ([r + NF for r in rows] if args.noise_free else [])
    per_seed = {r: {} for r in names}
    for d in sorted(done, key=lambda d: d["seed"]):
        per_seed[d["row"]][str(d["seed"])] = {k: d[k] for k in ("metrics", "train_s", "gen_s", "noise_free_s", "total_s", "final_loss")}
        if d["metrics_nf"] is not None: per_seed[d["row"] + NF][str(d["seed"])] = dict(metrics=d["metrics_nf"])
    flat = {r: {s: v["metrics"] for s, v in by.items()} for r, by in per_seed.items()}
    result = dict(
        small=small, label=None,
        command="python " + " ".join(shlex.quote(a) for a in ([sys.argv[0]] + (argv if argv is not None else sys.argv[1:]))),
        budget=dict(seeds=n_seeds, steps=steps, seconds=seconds, samples=samples, n_test=len(gt), n_dances=n_dances,
                    sample_steps=sample_steps, jobs=jobs, threads=threads, rows=rows, norm_eps=args.norm_eps),
        data=str(root), config=base.to_dict(), overrides=overrides,
        rows=names, switches={r: dict(HARNESS_ROWS)[r] for r in rows}, metrics=list(METRICS), better=BETTER,
        noise_free=bool(args.noise_free), summary=summarize(flat), paired=paired(flat, all_claims(rows)), per_seed=per_seed,
        wall_s={r: sum(v["total_s"] for v in per_seed[r].values()) for r in rows}, elapsed_s=elapsed,
        machine=dict(python=platform.python_version(), cpus=os.cpu_count(), cpu=cpu_name(),
                     torch=torch_version()), code=code_version(), paper=PAPER)
    result["label"] = run_label(small, result["budget"])
    write_json(result, out / "ablation.json", start, argv)
    figure(result, out / "ablation.png")
    print("\n" + report(result))
    print(f"wrote {out / 'ablation.json'} and {out / 'ablation.png'}")
    return result


def reanalyze(result: dict) -> dict:
    "A stored result with its summary, paired comparisons and label recomputed from its per-seed values."
    flat = {r: {s: v["metrics"] for s, v in by.items()} for r, by in result["per_seed"].items()}
    base = [r for r in result["rows"] if not r.endswith(NF)]
    return dict(result, summary=summarize(flat), paired=paired(flat, all_claims(base)),
                label=run_label(result["small"], result["budget"]))


FULL_BUDGET = dict(seeds=5, steps=300, seconds=60.0, samples=2, n_dances=48)


def run_label(small: bool, budget: dict) -> str:
    "What a run is: the small version, the full budget, or one that differs from it (and how: reduced or enlarged)."
    if small: return SMALL
    diff = {k: (budget[k], v) for k, v in FULL_BUDGET.items() if budget.get(k) != v}
    if not diff: return "full budget"
    kind = "reduced" if all(a < v for a, v in diff.values()) else "enlarged" if all(a > v for a, v in diff.values()) else "changed"
    return f"{kind} budget: " + ", ".join(f"{k} {a:g} (full {v:g})" for k, (a, v) in diff.items())


def _progress(r, i, n, t0):
    m = r["metrics"]
    print(f"  [{i}/{n} {time.perf_counter() - t0:5.0f} s] {r['row']:8s} seed {r['seed']}: train {r['train_s']:.0f} s, "
          f"dance {r['gen_s']:.0f} s, noise-free {r['noise_free_s']:.0f} s; " + ", ".join(f"{k} {fmt(k, m[k])}" for k in METRICS), flush=True)


if __name__ == "__main__":
    main()
