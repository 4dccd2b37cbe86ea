#!/usr/bin/env python
"""Benchmark of longdancediff.train: training throughput (examples per second) and peak memory of `train()` at the
toy, demo and paper presets on this machine's CPU (or a GPU with --device cuda), and under `torchrun` with 2 processes
(gloo on CPU), plus the time a full preset run would take at that throughput; each preset in float32 and with the
denoiser under bfloat16 autocast (`train(..., precision="bf16")`), with the ratio of the two measured in the same run.

Every case runs `longdancediff.train.train` itself (the real loop: losses, MI heads, AdamW, EMA, logging,
checkpoint at the end) in a fresh subprocess, on synthetic in-memory windows of the preset's shapes (so the
figures measure training, not music-feature extraction). Throughput is taken from the log's timestamps after the
first step (which pays for allocations), as global examples per second. Peak memory is the child's resident-set
high-water mark (ru_maxrss; for torchrun the largest over the ranks), in MiB; with CUDA also
torch.cuda.max_memory_allocated.

    python benchmarks/perf/bench_train.py --quick          # few steps per case (toy 12, demo 4, paper 3; torchrun toy 12)
    python benchmarks/perf/bench_train.py                  # more steps for steadier figures
    python benchmarks/perf/bench_train.py --presets toy --threads 2
    python benchmarks/perf/bench_train.py --precisions fp32      # float32 only
    python benchmarks/perf/bench_train.py --device cuda          # on a GPU (pinned memory, non-blocking copies, NCCL for torchrun)
"""
import argparse, json, os, resource, subprocess, sys, tempfile, time
from pathlib import Path


def synthetic_data(config, n: int):
    """`n` deterministic random windows `(music, past, future)` of the config's shapes, one batch of them drawn once and
    repeated, and an identity normalizer."""
    import numpy as np, torch
    from longdancediff.data import Normalizer
    from longdancediff.checkpoints import RunNormalizer

    def window(i: int) -> dict:
        g = torch.Generator().manual_seed(i)
        return {"music": torch.randn(config.music_len, config.music_dim, generator=g),
                "past": torch.randn(config.past_len, config.motion_dim, generator=g),
                "future": torch.randn(config.future_len, config.motion_dim, generator=g)}
    pool = [window(i) for i in range(min(n, config.batch_size))]   # drawn once: a GPU step must not wait for randn

    class Windows(torch.utils.data.Dataset):
        def __len__(self): return n
        def __getitem__(self, i): return pool[i % len(pool)]
    norm = RunNormalizer(Normalizer(np.zeros(config.motion_dim), np.ones(config.motion_dim)),
                         Normalizer(np.zeros(config.music_dim), np.ones(config.music_dim)))
    return Windows(), None, norm


def child(args) -> dict:
    "One case, inside its own process (possibly one rank of torchrun)."
    import torch
    if args.threads: torch.set_num_threads(args.threads)
    from longdancediff.model import Config
    from longdancediff.train import train, dist_info
    from longdancediff.checkpoints import read_log
    config = Config.from_preset(args.preset, steps=args.steps, log_every=1, ckpt_every=10 ** 9, val_every=10 ** 9)
    data = synthetic_data(config, n=config.batch_size * (args.steps + 1))
    res = train(config, None, args.out, progress=False, device=args.device, datasets=data, precision=args.precision)
    info = dist_info()
    out = {"rank": info.rank, "world_size": info.world_size, "maxrss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}
    if args.device.startswith("cuda"): out["cuda_peak_mib"] = torch.cuda.max_memory_allocated() / 2 ** 20
    if info.is_main:
        log = read_log(args.out)
        t = [r["elapsed_s"] for r in log]
        out.update(preset=args.preset, precision=args.precision, steps=len(log), batch=config.batch_size, threads=torch.get_num_threads(),
                   examples_per_s=(len(t) - 1) * config.batch_size / (t[-1] - t[0]) if len(t) > 1 else float("nan"),
                   first_step_s=t[0], full_steps=Config.from_preset(args.preset).steps)
    return out


def run_case(preset: str, steps: int, nproc: int, device: str, threads: int | None, precision: str = "fp32") -> dict:
    with tempfile.TemporaryDirectory(prefix="ldd-bench-train-") as tmp:
        res_files = [Path(tmp) / f"res{r}.json" for r in range(nproc)]
        cmd = [__file__, "--child", "--preset", preset, "--steps", str(steps), "--out", str(Path(tmp) / "run"),
               "--device", device, "--precision", precision, "--result", str(Path(tmp) / "res{rank}.json")] + ["--threads", str(threads or 0)]
        if nproc > 1: cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", str(nproc)] + cmd
        else: cmd = [sys.executable] + cmd
        env = {**os.environ, **({"OMP_NUM_THREADS": str(threads)} if threads else {})}
        t0 = time.perf_counter()
        p = subprocess.run(cmd, env=env, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if p.returncode: raise RuntimeError(f"{preset} x{nproc} failed:\n{p.stderr[-3000:]}")
        rows = [json.loads(f.read_text()) for f in res_files]
    main = next(r for r in rows if r["rank"] == 0)
    main["maxrss_mib"] = max(r["maxrss_mib"] for r in rows)
    main["nproc"], main["wall_s"] = nproc, wall
    return main


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="few steps per case")
    ap.add_argument("--presets", nargs="+", default=["toy", "demo", "paper"], choices=["toy", "demo", "paper"])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--threads", type=int, default=1, help="torch threads per process (0 = torch's default)")
    ap.add_argument("--no-torchrun", action="store_true", help="skip the 2-process case")
    ap.add_argument("--precisions", default="fp32,bf16", help="comma-separated: fp32, bf16 (default both)")
    ap.add_argument("--precision", default="fp32", help=argparse.SUPPRESS)
    # child mode
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--preset", help=argparse.SUPPRESS); ap.add_argument("--steps", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--out", help=argparse.SUPPRESS); ap.add_argument("--result", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        res = child(args)
        Path(args.result.format(rank=res["rank"])).write_text(json.dumps(res))
        return
    threads = args.threads or None
    import torch
    from bench_common import machine
    precisions = [p for p in args.precisions.split(",") if p]
    bad = [p for p in precisions if p not in ("fp32", "bf16")]
    if bad: raise SystemExit(f"--precisions: unknown {bad}; choose from fp32, bf16")
    gpu = f"{torch.cuda.get_device_name(0)} (CUDA {torch.version.cuda}); " if args.device.startswith("cuda") and torch.cuda.is_available() else ""
    print(f"machine: {gpu}{machine()}; {threads or 'default'} thread(s) per training process")
    steps = {"toy": 12, "demo": 4, "paper": 3} if args.quick else {"toy": 60, "demo": 20, "paper": 6}
    cases = [(p, steps[p], 1, pr) for p in args.presets for pr in precisions]
    one_gpu = args.device.startswith("cuda") and torch.cuda.device_count() < 2
    if one_gpu and not args.no_torchrun: print("the 2-process case skipped: it needs two GPUs, and this machine has fewer")
    if not args.no_torchrun and not one_gpu and "toy" in args.presets: cases.append(("toy", steps["toy"], 2, precisions[0]))
    rows = []
    print(f"{'preset':7s} {'prec':>5s} {'procs':>5s} {'batch':>5s} {'steps':>5s} {'ex/s':>9s} {'s/step':>8s} {'1st step s':>10s} "
          f"{'peak MiB':>9s} {'full preset at this rate':>25s}")
    for preset, n, nproc, prec in cases:
        r = run_case(preset, n, nproc, args.device, threads, prec)
        rows.append(r)
        full_s = r["full_steps"] * r["batch"] / r["examples_per_s"]
        full = f"{full_s / 3600:.1f} h" if full_s > 3600 else f"{full_s / 60:.1f} min"
        print(f"{preset:7s} {prec:>5s} {nproc:5d} {r['batch']:5d} {r['steps']:5d} {r['examples_per_s']:9.1f} "
              f"{r['batch'] / r['examples_per_s']:8.3f} {r['first_step_s']:10.2f} {r['maxrss_mib']:9.0f} "
              f"{full:>25s}" + (f"  cuda peak {r['cuda_peak_mib']:.0f} MiB" if "cuda_peak_mib" in r else ""), flush=True)
    summary = "; ".join(f"{r['preset']} {r['precision']} x{r['nproc']} {r['examples_per_s']:.1f} ex/s ({r['maxrss_mib']:.0f} MiB)"
                        for r in rows)
    by = {(r["preset"], r["precision"], r["nproc"]): r["examples_per_s"] for r in rows}
    for p in args.presets:
        if (p, "fp32", 1) in by and (p, "bf16", 1) in by:
            print(f"{p}: bf16 / fp32 throughput {by[(p, 'bf16', 1)] / by[(p, 'fp32', 1)]:.2f}x (same run)")
    print(f"bench_train ({args.device}, {threads or 'default'} thread(s)/process): {summary}")


if __name__ == "__main__":
    main()
