#!/usr/bin/env python
"""Speed at the edges of a generated chunk: does the Conv1d embedding's padding make the first and last predicted
frames move faster than the rest?

Trains the `toy` preset (Conv1d embeddings of width 3) on the cached toy dataset once per padding
(`embed_padding` "zeros" and "replicate") and seed, everything else equal, then, on the same validation windows
for every run, samples one future chunk given the true past and music (DDIM, the preset's steps) and measures the
mean joint speed (m/s, FK joints of the denormalized motion) of every step of the chunk: the seam (last past frame
to first predicted frame), the first step (predicted frame 0 to 1), the interior steps and the last step (frame
F-2 to F-1). The true futures of the same windows give the data's values. Prints per run and per padding the mean
and a 95 % interval over seeds (Student t), and writes everything to a JSON file.

    python benchmarks/experiments/edge_spike.py                      # 3 seeds x 2 paddings x 1500 steps, about 10-15 min on 1 thread
    python benchmarks/experiments/edge_spike.py --steps 300 --seeds 2 --out /tmp/edge.json     # a quick look
"""
import argparse, json, sys, tempfile, time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # benchmarks/: bench_common, the shared helpers
from bench_common import command_line, machine, run_start, store_result


def mean_ci(xs) -> tuple[float, float]:
    "Mean and half-width of its 95 % Student-t interval (nan for fewer than 2 values)."
    from longdancediff.evaluate import mean_interval
    return mean_interval(xs)


def step_speeds(motion: torch.Tensor, fps: float) -> torch.Tensor:
    "Mean joint speed (m/s) of each step `(B, T-1)` of denormalized motion `(B, T, 295)`."
    from longdancediff.losses import motion_joints
    j = motion_joints(motion)
    return ((j[:, 1:] - j[:, :-1]).norm(dim=-1) * fps).mean(-1)


def summarise(past: torch.Tensor, future: torch.Tensor, fps: float) -> dict:
    "Seam, first, interior and last step speeds (m/s), averaged over windows, of a chunk `future` after `past`."
    v = step_speeds(torch.cat([past[:, -1:], future], 1), fps).mean(0)      # (F,): step 0 is the seam
    return dict(seam=v[0].item(), first=v[1].item(), interior=v[2:-1].mean().item(), last=v[-1].item(),
                per_step=[round(x, 4) for x in v.tolist()])


def run(padding: str, seed: int, steps: int, data, windows, out_dir: Path, overrides: dict | None = None) -> dict:
    from longdancediff.model import Config, sample_future
    from longdancediff.train import train
    from longdancediff.checkpoints import load_model
    c = Config.from_preset("toy", embed_padding=padding, seed=seed, steps=steps, log_every=steps, val_every=10 ** 9,
                      ckpt_every=10 ** 9, **(overrides or {}))
    t0 = time.time()
    res = train(c, data, out_dir / f"{padding}-{seed}", progress=False, threads=1)
    model, c, norm = load_model(res.checkpoint)
    music, past, future = windows
    g = torch.Generator().manual_seed(1000 + seed)
    pred = sample_future(model, music, past, generator=g)
    s = summarise(norm.denormalize(past), norm.denormalize(pred), c.fps)
    s.update(padding=padding, seed=seed, steps=steps, train_s=round(time.time() - t0, 1))
    return s


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=1500, help="training steps per run (default 1500)")
    ap.add_argument("--seeds", type=int, default=3, help="seeds per padding (default 3)")
    ap.add_argument("--windows", type=int, default=64, help="validation windows to sample (default 64)")
    ap.add_argument("--paddings", nargs="+", default=["zeros", "replicate"])
    ap.add_argument("--vel-space", choices=["rep", "fk"], help="velocity loss of the runs (default: the toy preset's; "
                    "fk also sets lambda_vel=0.01)")
    ap.add_argument("--out", default=str(Path(__file__).resolve().parents[1] / "results" / "edge_spike.json"))
    ap.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    args = ap.parse_args(argv)
    start = run_start()
    torch.set_num_threads(args.threads)
    overrides = {} if args.vel_space is None else dict(vel_space=args.vel_space, **({"lambda_vel": 0.01} if args.vel_space == "fk" else {}))
    from longdancediff.model import Config
    from longdancediff.toy import toy_data_dir
    from longdancediff.train import build_datasets
    data = toy_data_dir(n=8, seconds=12, seed=0)
    c = Config.from_preset("toy", **overrides)
    _, val, norm = build_datasets(c, data, progress=False)[:3]
    n = min(args.windows, len(val))
    if n < 2: sys.exit(f"{data}: only {len(val)} validation windows")
    idx = np.random.default_rng(0).choice(len(val), n, replace=False)
    items = [val[int(i)] for i in idx]
    windows = tuple(torch.stack([x[k] for x in items]) for k in ("music", "past", "future"))
    truth = summarise(norm.denormalize(windows[1]), norm.denormalize(windows[2]), c.fps)
    print("machine:", machine())
    print(f"toy preset, embed_kernel={c.embed_kernel}, vel_space={c.vel_space}, lambda_vel={c.lambda_vel}, {args.steps} steps, {n} validation windows of {data}")
    print(f"data: seam {truth['seam']:.3f}  first {truth['first']:.3f}  interior {truth['interior']:.3f}  last {truth['last']:.3f} m/s")
    runs = []
    with tempfile.TemporaryDirectory() as tmp:
        for pad in args.paddings:
            for seed in range(args.seeds):
                r = run(pad, seed, args.steps, data, windows, Path(tmp), overrides)
                runs.append(r)
                print(f"{pad:9s} seed {seed}: seam {r['seam']:.3f}  first {r['first']:.3f}  interior {r['interior']:.3f}  "
                      f"last {r['last']:.3f} m/s  ({r['train_s']:.0f} s)", flush=True)
    summary = {}
    print(f"\nmean joint speed (m/s), mean and 95 % interval over {args.seeds} seeds; data in the last row")
    print(f"{'padding':10s} {'seam':>15s} {'first':>15s} {'interior':>15s} {'last':>15s} {'first/interior':>15s}")
    for pad in args.paddings:
        rs = [r for r in runs if r["padding"] == pad]
        row = {k: mean_ci([r[k] for r in rs]) for k in ("seam", "first", "interior", "last")}
        row["first_over_interior"] = mean_ci([r["first"] / r["interior"] for r in rs])
        row["last_over_interior"] = mean_ci([r["last"] / r["interior"] for r in rs])
        summary[pad] = row
        print(f"{pad:10s} " + " ".join(f"{row[k][0]:7.3f} +- {row[k][1]:4.3f}" for k in ("seam", "first", "interior", "last", "first_over_interior")))
    print(f"{'data':10s} " + " ".join(f"{truth[k]:7.3f}         " for k in ("seam", "first", "interior", "last"))
          + f" {truth['first'] / truth['interior']:7.3f}")
    result = dict(command=command_line(argv, __file__),
                  preset="toy", embed_kernel=c.embed_kernel, vel_space=c.vel_space, lambda_vel=c.lambda_vel, steps=args.steps, seeds=args.seeds, windows=n,
                  data=dict(n_songs=8, seconds=12, seed=0), truth=truth, summary=summary, runs=runs,
                  units="mean joint speed, m/s; intervals: 95 % Student t over seeds")
    out = store_result(args.out, result, start, argv, __file__)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
