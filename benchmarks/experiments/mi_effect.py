#!/usr/bin/env python
"""Does the MI term (switch I, notebook 07_mi) do what the paper claims, over several seeds, in each of its forms?

For each seed, trains the toy-preset denoiser with `train()` once per variant (same seed, data and budget; perceptual
losses off so that the MI term is the only difference; lambda_mi as given):

  I off           no MI term
  code            I on, mi_form="code" (debiased code MI, adversarial heads)
  code-detached   I on, mi_form="code", the mismatched-pairs term sends no gradient into the denoiser
  vsd             I on, mi_form="vsd" (eq. 6's sign, bounded: -JS between one frozen head's predictions)
  kl              I on, mi_form="kl" (eq. 6's -KL, capped per sample, between a trained genre head's predictions)

and measures on the validation windows (`dependence_report`): HSIC and linear predictability (held-out R^2) between
past windows and generated futures (lower = less dependent), the diversity of futures drawn for the same past
(metres, higher = more diverse), and the validation reconstruction loss at the last step (`val_recon`, lower = better
fit). Prints per-seed rows, the mean with a 95 % t-interval over seeds for every variant, the paired differences
(variant minus I off, same seed) with their 95 % t-intervals, and the time per run; `--out` writes all of it.

    python benchmarks/experiments/mi_effect.py --quick                                   # 2 seeds x 100 steps, a smoke test
    python benchmarks/experiments/mi_effect.py --out benchmarks/results/mi_effect.json  # 5 seeds x 500 steps
    python benchmarks/experiments/mi_effect.py --lambda-mi 0.1 --seeds 0 1 2 3 --variants "I off" vsd
    python benchmarks/experiments/mi_effect.py --seeds 0 1 2 --variants "I off" code vsd kl --out benchmarks/results/mi_forms.json

The JSON also records the date, the code version (git commit) and the machine (`bench_common`).
"""
import argparse, datetime, functools, json, math, platform, shlex, shutil, tempfile, time
from pathlib import Path
import sys

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # benchmarks/: bench_common, the shared helpers
from bench_common import machine

VARIANTS = ("I off", "code", "code-detached", "vsd", "kl")
KEYS = ("hsic", "r2", "diversity", "val_recon")
def mean_ci(xs) -> dict:
    "Mean and 95 % t-interval half-width of `xs` (None with fewer than 2 values)."
    from longdancediff.evaluate import mean_interval
    m, h = mean_interval(xs)
    h = None if math.isnan(h) else h
    return {"mean": m, "half": h, "lo": None if h is None else m - h, "hi": None if h is None else m + h, "n": len(xs)}


def fmt(ci, p=4) -> str:
    return f"{ci['mean']:.{p}f}" + (f" ± {ci['half']:.{p}f}" if ci["half"] is not None else "")


def variant_config(base, name: str, seed: int):
    if name == "I off": return base.replace(I=False, seed=seed)
    return base.replace(I=True, mi_form=name if name in ("vsd", "kl") else "code", seed=seed)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="2 seeds x 100 steps (a smoke test, not a measurement)")
    ap.add_argument("--steps", type=int, help="training steps per run (default 500)")
    ap.add_argument("--seeds", type=int, nargs="+", help="seeds (default 0 1 2 3 4)")
    ap.add_argument("--variants", nargs="+", choices=VARIANTS, default=list(VARIANTS))
    ap.add_argument("--lambda-mi", type=float, default=1.0)
    ap.add_argument("--perceptual", action="store_true", help="keep the motion perceptual losses on (switch M)")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", type=Path, help="write the per-seed rows and the summaries to this JSON file")
    args = ap.parse_args()
    from bench_common import command_line, run_start, store_result    # the code as the run begins; the benchmarks' one writer
    start = run_start()
    if "I off" not in args.variants: ap.error("--variants must include 'I off' (the paired differences are against it)")
    import torch
    torch.set_num_threads(args.threads)
    from longdancediff.model import Config
    from longdancediff.toy import toy_data_dir
    import longdancediff.train as T
    from longdancediff.mi import dependence_report, mi_term

    steps = args.steps or (100 if args.quick else 500)
    seeds = args.seeds or ([0, 1] if args.quick else [0, 1, 2, 3, 4])
    root = toy_data_dir(n=8, seconds=12, seed=0)
    base = Config.from_preset("toy", M=args.perceptual, lambda_mi=args.lambda_mi, steps=steps, log_every=steps,
                         val_every=steps, ckpt_every=steps)
    data = T.build_datasets(base, root)
    print(machine())
    rows = {v: [] for v in args.variants}
    print(f"toy data: {len(data[0])} train / {len(data[1])} val windows; {steps} steps, lambda_mi={args.lambda_mi}, "
          f"M={'on' if args.perceptual else 'off'}, {args.threads} thread(s)")
    print(f"{'seed':>4s} {'variant':14s} " + " ".join(f"{k:>10s}" for k in KEYS) + f" {'hsic_data':>10s} {'train s':>8s} {'total s':>8s}")
    with tempfile.TemporaryDirectory(prefix="ldd-mi-") as tmp:
        for seed in seeds:
            for name in args.variants:
                out = Path(tmp) / f"{name.replace(' ', '_')}-{seed}"
                cfg = variant_config(base, name, seed)
                t0 = time.perf_counter()
                T.mi_term = functools.partial(mi_term, detach_mismatched=True) if name == "code-detached" else mi_term
                try: T.train(cfg, root, out, progress=False, datasets=data)
                finally: T.mi_term = mi_term
                dt = time.perf_counter() - t0
                last = json.loads((out / T.LOG_NAME).read_text().splitlines()[-1])
                model, _, norm = T.load_model(out)
                r = dependence_report(model, data[1], norm, n_pasts=128, n_samples=4, seed=seed)
                r.update(val_recon=last["val_recon"], seed=seed, train_s=dt, total_s=time.perf_counter() - t0)
                rows[name].append(r)
                print(f"{seed:4d} {name:14s} " + " ".join(f"{r[k]:10.4f}" for k in KEYS) +
                      f" {r['hsic_data']:10.4f} {dt:8.1f} {r['total_s']:8.1f}", flush=True)
                shutil.rmtree(out)
    summary = {v: {k: mean_ci([r[k] for r in rs]) for k in KEYS + ("total_s",)} for v, rs in rows.items()}
    paired = {v: {k: mean_ci([b[k] - a[k] for a, b in zip(rows["I off"], rows[v])]) for k in KEYS}
              for v in args.variants if v != "I off"}
    print(f"\nmean ± 95 % t-interval half-width over {len(seeds)} seeds")
    print(f"{'variant':14s} " + " ".join(f"{k:>18s}" for k in KEYS) + f" {'s per run':>10s}")
    for v in args.variants:
        print(f"{v:14s} " + " ".join(f"{fmt(summary[v][k]):>18s}" for k in KEYS) + f" {summary[v]['total_s']['mean']:10.1f}")
    print("\npaired difference, variant minus I off (same seed): mean ± 95 % t-interval half-width")
    for v, d in paired.items():
        print(f"{v:14s} " + " ".join(f"{fmt(d[k]):>18s}" for k in KEYS))
    if args.out:
        res = {"command": command_line(script=__file__),
               "steps": steps, "seeds": seeds, "lambda_mi": args.lambda_mi, "perceptual": args.perceptual,
               "threads": args.threads, "preset": "toy", "train_windows": len(data[0]), "val_windows": len(data[1]),
               "torch": torch.__version__, "python": platform.python_version(),
               "variants": list(args.variants), "rows": rows, "summary": summary, "paired_vs_I_off": paired,
               "interval": "95 % Student t over seeds (mean ± half)"}
        store_result(args.out, res, start, script=__file__)
        print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
