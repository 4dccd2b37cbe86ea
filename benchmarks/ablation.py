#!/usr/bin/env python
"""Table 2 of the paper in the toy world: the ablation of motion perceptual losses (M), the GTM layer (G), the shared
past/future embedding (S) and the MI term (I).

Trains the six rows of Table 2 (no switch; M; M+S; M+G; M+G+S; M+G+S+I) on the toy dataset with `train()` at the
toy preset, the same seed, data and number of steps for every row; then, for every row, generates dances for the
test-split music, seeded with the first `past_len` frames of the ground-truth test dance (the paper's setting:
`keep_seed=True`), `--samples` seeds per test dance, and scores them with `longdancediff.metrics.evaluate` against
the test split's ground truth. Prints our table and the paper's (AIST++) numbers side by side; the toy numbers are
not comparable with the paper's, only the rows among themselves are (and with one seed and a small budget, only
large differences mean anything). Results are also written to OUT/ablation.json.

    python benchmarks/ablation.py --quick             # toy data n=32 (4 test dances), 100 steps a row, 2 samples each
    python benchmarks/ablation.py                     # toy data n=96 (12 test dances), the toy preset's 300 steps, 4 samples
    python benchmarks/ablation.py --steps 1000 --set lambda_vel=0.01 --set lambda_contact=0.01
"""
import argparse, json, math, shutil, sys, time
from pathlib import Path

ROWS = [  # name, switches; Table 2 of the paper from top to bottom
    ("none", dict(M=False, G=False, S=False, I=False)),
    ("M", dict(M=True, G=False, S=False, I=False)),
    ("M+S", dict(M=True, G=False, S=True, I=False)),
    ("M+G", dict(M=True, G=True, S=False, I=False)),
    ("M+G+S", dict(M=True, G=True, S=True, I=False)),
    ("M+G+S+I", dict(M=True, G=True, S=True, I=True)),
]
PAPER = {  # Table 2 (AIST++ test set); Freezing as a fraction
    "none":    dict(FID_k=35.6, FID_g=15.03, Dist_k=6.11, Dist_g=5.01, BeatAlign=0.229, Freezing=0.305),
    "M":       dict(FID_k=28.13, FID_g=11.35, Dist_k=8.09, Dist_g=5.78, BeatAlign=0.229, Freezing=0.266),
    "M+S":     dict(FID_k=23.43, FID_g=12.69, Dist_k=8.18, Dist_g=6.03, BeatAlign=0.233, Freezing=0.281),
    "M+G":     dict(FID_k=23.58, FID_g=9.22, Dist_k=7.10, Dist_g=6.17, BeatAlign=0.232, Freezing=0.277),
    "M+G+S":   dict(FID_k=24.32, FID_g=11.75, Dist_k=8.89, Dist_g=6.20, BeatAlign=0.235, Freezing=0.275),
    "M+G+S+I": dict(FID_k=27.35, FID_g=12.78, Dist_k=12.01, Dist_g=7.29, BeatAlign=0.265, Freezing=0.242),
}
KEYS = ("FID_k", "FID_g", "Dist_k", "Dist_g", "BeatAlign", "Freezing")


def parse_set(items):
    out = {}
    for it in items or []:
        k, _, v = it.partition("=")
        try: out[k] = json.loads(v)
        except json.JSONDecodeError: out[k] = v
    return out


def test_set(root, config, cache_dir):
    """Ground-truth test dances (joints), their seed motions (first past_len frames), the music beats for Beat Align
    (the toy dataset's true beat frames from toy_info.json; otherwise the 438-d features, whose column 53 is the beat)
    and the music paths."""
    import numpy as np
    from longdancediff.data import AISTPP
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


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="small data, 100 steps a row, 2 samples per test dance")
    ap.add_argument("--out", default="runs/ablation", help="run directory (one subdirectory per row)")
    ap.add_argument("--data", help="dataset directory (default: a cached toy dataset)")
    ap.add_argument("--steps", type=int, help="training steps per row (default: toy preset's, 100 with --quick)")
    ap.add_argument("--samples", type=int, help="generated dances per test dance (default 4, 2 with --quick)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--set", action="append", metavar="KEY=VALUE", help="override a Config field for every row")
    ap.add_argument("--rows", nargs="+", choices=[r for r, _ in ROWS], help="only these rows")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()

    import warnings
    import numpy as np, torch
    torch.set_num_threads(args.threads)
    warnings.filterwarnings("once")
    from longdancediff.model import Config
    from longdancediff.data import toy_data_dir
    from longdancediff.train import train, default_cache_dir
    from longdancediff.sampling import load_dance_model, generate
    from longdancediff.metrics import evaluate

    root = Path(args.data) if args.data else toy_data_dir(n=32 if args.quick else 96, seconds=12, seed=0)
    steps = args.steps or (100 if args.quick else Config.preset("toy").steps)
    n_samples = args.samples or (2 if args.quick else 4)
    overrides = dict(steps=steps, seed=args.seed, log_every=max(1, steps // 10), val_every=steps, ckpt_every=steps,
                     **parse_set(args.set))
    out = Path(args.out); out.mkdir(parents=True, exist_ok=True)
    feats = default_cache_dir()
    base = Config.preset("toy", **overrides)
    gt, seeds, music, paths = test_set(root, base, feats)
    n_frames = min(len(g) for g in gt)
    print(f"data {root}: {len(gt)} test dances of {n_frames / base.fps:.1f} s; {steps} steps a row, "
          f"{n_samples} samples per test dance, seed {args.seed}", flush=True)

    results = {}
    for name, switches in ROWS:
        if args.rows and name not in args.rows: continue
        cfg = base.replace(**switches)
        run = out / name.replace("+", "_")
        if run.exists(): shutil.rmtree(run)
        t0 = time.perf_counter()
        res = train(cfg, root, run, progress=False, cache_dir=feats)
        t_train = time.perf_counter() - t0
        dm = load_dance_model(run)
        pred, pm = [], []
        for i, (seed, p) in enumerate(zip(seeds, paths)):
            dances = generate(dm, [p] * n_samples, seconds=n_frames / cfg.fps, seed_motion=seed, keep_seed=True,
                              seed=[args.seed * 1000 + 100 * i + k for k in range(n_samples)], cache_dir=feats)
            pred += [d.joints for d in dances]; pm += [music[i]] * n_samples
        m = evaluate(pred, gt, music=pm, n_frames=n_frames, allow_short=True)
        results[name] = {k: m[k] for k in KEYS} | {"train_s": t_train, "final_loss": res.history[-1]["loss"],
                                                   "final_recon": res.history[-1]["recon"],
                                                   "val_loss": res.history[-1].get("val_loss")}
        print(f"  {name:8s} trained in {t_train:5.1f} s; " + ", ".join(f"{k} {m[k]:.3f}" for k in KEYS), flush=True)

    def fmt(k, v):
        if v is None or (isinstance(v, float) and not math.isfinite(v)): return "-"
        return f"{100 * v:.1f}%" if k == "Freezing" else f"{v:.3f}" if k == "BeatAlign" else f"{v:.2f}"
    head = f"{'row':9s} " + " ".join(f"{k:>9s}" for k in KEYS)
    print(f"\nTable 2, toy world ({steps} steps, seed {args.seed}; ours)                 | paper (AIST++)")
    print(head + "   | " + " ".join(f"{k:>8s}" for k in KEYS))
    for name, _ in ROWS:
        if name not in results: continue
        r, p = results[name], PAPER[name]
        print(f"{name:9s} " + " ".join(f"{fmt(k, r[k]):>9s}" for k in KEYS) + "   | " + " ".join(f"{fmt(k, p[k]):>8s}" for k in KEYS))
    (out / "ablation.json").write_text(json.dumps({"steps": steps, "seed": args.seed, "samples": n_samples, "data": str(root),
                                                   "overrides": overrides, "ours": results, "paper": PAPER}, indent=1))
    full = results.get("M+G+S+I"); nomi = results.get("M+G+S")
    if full and nomi:
        print(f"ablation: I on vs off (M+G+S): Dist_k {nomi['Dist_k']:.2f} -> {full['Dist_k']:.2f}, Dist_g {nomi['Dist_g']:.2f} -> "
              f"{full['Dist_g']:.2f}, Freezing {100 * nomi['Freezing']:.1f}% -> {100 * full['Freezing']:.1f}% ({steps} steps, toy)")
    else:
        print(f"ablation: {len(results)} rows trained and scored ({steps} steps, toy)")


if __name__ == "__main__":
    main()
