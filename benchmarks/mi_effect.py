#!/usr/bin/env python
"""Does the MI term (switch I, notebook 07_mi) do what the paper claims, over several seeds?

For each seed, trains the toy-preset denoiser twice with `train()` (same seed, data and budget; perceptual losses off
so that the MI term is the only difference; lambda_mi as given), once with I off and once with I on, and measures on
the validation windows (`dependence_report`): HSIC and linear predictability (held-out R^2) between past windows and
generated futures (lower = less dependent) and the diversity of futures drawn for the same past (metres, higher =
more diverse). Prints per-seed rows, the mean over seeds, and a one-line summary.

    python benchmarks/mi_effect.py --quick          # 2 seeds x 200 steps
    python benchmarks/mi_effect.py                  # 3 seeds x 1000 steps
    python benchmarks/mi_effect.py --lambda-mi 0.1 --seeds 0 1 2 3
"""
import argparse, shutil, statistics, tempfile, time
from pathlib import Path


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="2 seeds x 200 steps")
    ap.add_argument("--steps", type=int)
    ap.add_argument("--seeds", type=int, nargs="+")
    ap.add_argument("--lambda-mi", type=float, default=1.0)
    ap.add_argument("--perceptual", action="store_true", help="keep the motion perceptual losses on (switch M)")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    import torch
    torch.set_num_threads(args.threads)
    from longdancediff.model import Config
    from longdancediff.data import toy_data_dir
    from longdancediff.train import train, build_datasets, load_model
    from longdancediff.mi import dependence_report

    steps = args.steps or (200 if args.quick else 1000)
    seeds = args.seeds or ([0, 1] if args.quick else [0, 1, 2])
    root = toy_data_dir(n=8, seconds=12, seed=0)
    base = Config.preset("toy", M=args.perceptual, lambda_mi=args.lambda_mi, steps=steps, log_every=steps,
                         val_every=steps, ckpt_every=steps)
    data = build_datasets(base, root)
    keys = ("hsic", "r2", "diversity")
    rows = {"I off": [], "I on": []}
    print(f"toy data {root}: {len(data[0])} train / {len(data[1])} val windows; {steps} steps, lambda_mi={args.lambda_mi}, "
          f"M={'on' if args.perceptual else 'off'}")
    print(f"{'seed':>4s} {'run':6s} " + " ".join(f"{k:>10s}" for k in keys) + f" {'hsic_data':>10s} {'train s':>8s}")
    with tempfile.TemporaryDirectory(prefix="ldd-mi-") as tmp:
        for seed in seeds:
            for name, I in (("I off", False), ("I on", True)):
                out = Path(tmp) / f"{name.replace(' ', '_')}-{seed}"
                t0 = time.perf_counter()
                train(base.replace(I=I, seed=seed), root, out, progress=False, datasets=data)
                dt = time.perf_counter() - t0
                model, _, norm = load_model(out)
                r = dependence_report(model, data[1], norm, n_pasts=128, n_samples=4, seed=seed)
                rows[name].append(r)
                print(f"{seed:4d} {name:6s} " + " ".join(f"{r[k]:10.4f}" for k in keys) + f" {r['hsic_data']:10.4f} {dt:8.1f}", flush=True)
                shutil.rmtree(out)
    mean = {n: {k: statistics.mean(r[k] for r in rs) for k in keys} for n, rs in rows.items()}
    for n in rows: print(f"mean {n:6s} " + " ".join(f"{mean[n][k]:10.4f}" for k in keys))
    wins = {k: sum((b[k] < a[k]) if k != "diversity" else (b[k] > a[k]) for a, b in zip(rows["I off"], rows["I on"])) for k in keys}
    print(f"mi_effect ({steps} steps, {len(seeds)} seeds, lambda_mi={args.lambda_mi}): HSIC {mean['I off']['hsic']:.3f} -> "
          f"{mean['I on']['hsic']:.3f} (lower in {wins['hsic']}/{len(seeds)}), R^2 {mean['I off']['r2']:.3f} -> {mean['I on']['r2']:.3f} "
          f"(lower in {wins['r2']}/{len(seeds)}), diversity {mean['I off']['diversity']:.4f} -> {mean['I on']['diversity']:.4f} m "
          f"(higher in {wins['diversity']}/{len(seeds)})")


if __name__ == "__main__":
    main()
