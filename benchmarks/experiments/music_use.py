#!/usr/bin/env python
"""Does a trained model read the music? And how much does it read the past?

On validation windows of a dataset, noise the true future to a diffusion step t, predict the clean future with the
model, and compare the prediction with what it becomes when the music is swapped for another window's music
(rolled by one in the batch), replaced by the null condition (models trained with cond_drop_prob > 0), or when the
past is swapped. Prints, per t, the prediction error (mean squared, normalized units) of each variant and the mean
squared change of the prediction. A model that uses the music changes its prediction when the music changes.

    python benchmarks/experiments/music_use.py --data toy_data                       # the bundled demo model
    python benchmarks/experiments/music_use.py --data toy_data --checkpoint runs/demo/checkpoint.pt
    python benchmarks/experiments/music_use.py --toy                                 # a small cached toy dataset instead of --data
"""
import argparse
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # benchmarks/: bench_common, the shared helpers
from bench_common import machine


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", help="dataset directory (toy dataset or aist_plusplus_final)")
    ap.add_argument("--toy", action="store_true", help="use a cached 8-song toy dataset (made on first use) instead of --data")
    ap.add_argument("--checkpoint", help="checkpoint or run directory (default: the bundled demo model)")
    ap.add_argument("--windows", type=int, default=128, help="validation windows to use (default 128)")
    ap.add_argument("--steps", type=int, nargs="+", default=[50, 300, 700], help="diffusion steps t to test")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    if not args.data and not args.toy: ap.error("give --data DIR or --toy")
    from longdancediff.cli import _asset, DEMO_CHECKPOINT
    from longdancediff.train import build_datasets
    from longdancediff.checkpoints import load_model
    from longdancediff.toy import toy_data_dir
    from longdancediff.diffusion import NoiseSchedule, q_sample
    ckpt = args.checkpoint or _asset(DEMO_CHECKPOINT)
    model, c, norm = load_model(ckpt)
    model.eval()
    data = toy_data_dir(n=8, seconds=12, seed=0) if args.toy else args.data
    _, val = build_datasets(c, data, normalizer=norm, progress=False)[:2]
    n = min(args.windows, len(val))
    if n < 2: sys.exit(f"{data}: only {len(val)} validation windows; need at least 2")
    idx = np.random.default_rng(args.seed).choice(len(val), n, replace=False)
    items = [val[int(i)] for i in idx]
    music, past, future = (torch.stack([x[k] for x in items]) for k in ("music", "past", "future"))
    sched = NoiseSchedule(c.T, c.schedule)
    other = torch.roll(torch.arange(n), 1)
    g = torch.Generator().manual_seed(args.seed)
    print("machine:", machine())
    print(f"{ckpt}: preset {c.preset}, {n} validation windows of {data}; mean squared values in normalized units")
    print(f"  {'t':>4s} {'error':>8s} {'music swapped':>14s} {'null music':>11s} {'past swapped':>13s} "
          f"{'change (music)':>15s} {'change (past)':>14s}")
    with torch.no_grad():
        for t in args.steps:
            if not 0 <= t < c.T: sys.exit(f"t={t} is outside [0, T={c.T})")
            tt = torch.full((n,), t)
            noisy, _ = q_sample(sched, future, tt, torch.randn(future.shape, generator=g))
            base = model(music, past, noisy, tt)
            swapped_music = model(music[other], past, noisy, tt)
            null = model(music, past, noisy, tt, music_mask=torch.zeros(n, dtype=torch.bool)) if c.cond_drop_prob > 0 else None
            swapped_past = model(music, past[other], noisy, tt)
            err = lambda x: ((x - future) ** 2).mean().item()
            change = lambda x: ((x - base) ** 2).mean().item()
            print(f"  {t:4d} {err(base):8.4f} {err(swapped_music):14.4f} {err(null) if null is not None else float('nan'):11.4f} "
                  f"{err(swapped_past):13.4f} {change(swapped_music):15.5f} {change(swapped_past):14.5f}")
    print("change: mean squared difference from the prediction with the window's own music and past.")


if __name__ == "__main__":
    main()
