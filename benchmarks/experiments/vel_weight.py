#!/usr/bin/env python
"""The weight of the velocity term when it differences the normalized representation (`vel_space="rep"`, eq. 10
as printed) instead of FK joint positions (`vel_space="fk"`, weight 0.01 per (m/s)^2).

For several seeds: a freshly initialised toy-preset objective (MI term off) on one batch of toy training windows,
fixed noise and diffusion steps. With "fk" and `lambda_vel=0.01`, measure the velocity term's share s of the
total loss. Then, with "rep", the weight that gives the velocity term the same share s of its loss:
lambda = s * (loss without the velocity term) / ((1 - s) * rep velocity loss). Prints each seed, the mean and a
95 % interval (Student t), and the median.

    python benchmarks/experiments/vel_weight.py                 # 5 seeds, batch 64, a few seconds
    python benchmarks/experiments/vel_weight.py --seeds 10
"""
import argparse
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # benchmarks/: bench_common, the shared helpers
from bench_common import machine
from longdancediff.evaluate import mean_interval



def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--preset", default="toy")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    from longdancediff.model import Config
    from longdancediff.toy import toy_data_dir
    from longdancediff.train import build_datasets, TrainObjective
    fk_cfg = Config.from_preset(args.preset, vel_space="fk", lambda_vel=0.01, I=False)
    rep_cfg = fk_cfg.replace(vel_space="rep", lambda_vel=1.0)
    train_ds, _, norm = build_datasets(fk_cfg, toy_data_dir(n=8, seconds=12, seed=0), progress=False)[:3]
    rows = []
    print("machine:", machine())
    print(f"{args.preset} preset at initialisation, {args.batch} toy training windows per seed")
    for seed in range(args.seeds):
        g = torch.Generator().manual_seed(seed)
        items = [train_ds[int(i)] for i in torch.randint(0, len(train_ds), (args.batch,), generator=g)]
        music, past, future = (torch.stack([x[k] for x in items]) for k in ("music", "past", "future"))
        t = torch.randint(0, fk_cfg.T, (args.batch,), generator=g)
        noise = torch.randn(future.shape, generator=g)
        torch.manual_seed(seed)
        obj = TrainObjective(fk_cfg, norm)
        with torch.no_grad():
            fk = obj(music, past, future, t, noise)
            obj.config = rep_cfg
            rp = obj(music, past, future, t, noise)
        share = fk_cfg.lambda_vel * fk["vel"].item() / fk["loss"].item()
        rest = rp["loss"].item() - rep_cfg.lambda_vel * rp["vel"].item()
        lam = share * rest / ((1 - share) * rp["vel"].item())
        rows.append((share, lam))
        print(f"seed {seed}: fk velocity {fk['vel'].item():8.2f} (m/s)^2 = {share:.1%} of the loss; "
              f"rep velocity {rp['vel'].item():.4f}, recon {rp['recon'].item():.4f} -> lambda_vel {lam:6.2f}")
    a = np.array(rows)
    for name, col in (("share of the fk term", 0), ("matching rep lambda_vel", 1)):
        x = a[:, col]; half = mean_interval(x)[1]
        print(f"{name}: mean {x.mean():.3f} +- {half:.3f} (95 %), median {np.median(x):.3f}")


if __name__ == "__main__":
    main()
