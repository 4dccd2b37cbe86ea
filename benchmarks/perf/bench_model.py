#!/usr/bin/env python
"""Benchmark of longdancediff.model: time and peak memory of one denoising forward pass (eval mode, no grad) of
`Denoiser` at the toy and paper presets, batch 1 and 32, plus parameters and FLOPs per forward.

Each case runs in a fresh subprocess so its memory figure is its own:
  * CPU: peak resident memory of one (warm) forward pass above the resident memory just before it, from the
    kernel's high-water mark (/proc/self/status VmHWM, reset through /proc/self/clear_refs), in MiB. The child runs
    with MALLOC_MMAP_THRESHOLD_=65536 so that freed blocks above 64 KiB go back to the kernel and each pass's
    peak shows in the mark (small blocks reused from the heap are not seen: a slight underestimate). n/a where the
    kernel refuses the reset;
  * CUDA: torch.cuda.max_memory_allocated during the pass minus the memory allocated before it, in MiB.
Time: median wall time of `--repeats` passes after `--warmup` passes, in ms.

    python benchmarks/perf/bench_model.py --quick           # 1 warm-up, 3 timed passes per case
    python benchmarks/perf/bench_model.py                   # 3 warm-up, 20 timed passes
    python benchmarks/perf/bench_model.py --device cuda --presets paper --batches 1 32 128
"""
import argparse, json, os, statistics, subprocess, sys, time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # benchmarks/: bench_common, the shared helpers
from bench_common import machine


def _rss_kib(field: str) -> int:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith(field + ":"): return int(line.split()[1])
    return -1


def run_case(preset: str, batch: int, device: str, warmup: int, repeats: int, threads: int | None) -> dict:
    "Runs inside the child process."
    import torch
    if threads: torch.set_num_threads(threads)
    from longdancediff.model import Config, Denoiser, example_inputs, count_parameters, forward_flops
    c = Config.from_preset(preset)
    torch.manual_seed(0)
    m = Denoiser(c).to(device).eval()
    x = [a.to(device) for a in example_inputs(c, batch)]
    sync = torch.cuda.synchronize if device.startswith("cuda") else (lambda: None)
    with torch.no_grad():
        for _ in range(warmup): m(*x)
        sync()
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter(); m(*x); sync(); times.append(time.perf_counter() - t0)
        # memory of one more pass, measured on its own
        if device.startswith("cuda"):
            torch.cuda.reset_peak_memory_stats(); base = torch.cuda.memory_allocated()
            m(*x); sync()
            peak_mib = (torch.cuda.max_memory_allocated() - base) / 2 ** 20
        else:
            try:                                                    # reset the high-water mark (Linux >= 4.0)
                with open("/proc/self/clear_refs", "w") as fh: fh.write("5")
                base = _rss_kib("VmRSS")
                m(*x)
                peak_mib = max(0, _rss_kib("VmHWM") - base) / 1024
            except OSError:
                peak_mib = float("nan")
    return dict(preset=preset, batch=batch, device=device, threads=torch.get_num_threads(),
                ms=1e3 * statistics.median(times), ms_min=1e3 * min(times), peak_mib=peak_mib,
                params=count_parameters(m), gflop=forward_flops(c, batch) / 1e9)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="1 warm-up and 3 timed passes per case")
    ap.add_argument("--presets", nargs="+", default=["toy", "paper"])
    ap.add_argument("--batches", nargs="+", type=int, default=[1, 32])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--threads", type=int, default=None, help="torch threads (default: torch's choice)")
    ap.add_argument("--warmup", type=int, default=None)
    ap.add_argument("--repeats", type=int, default=None)
    ap.add_argument("--_child", default=None, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    warmup = a.warmup if a.warmup is not None else (1 if a.quick else 3)
    repeats = a.repeats if a.repeats is not None else (3 if a.quick else 20)
    if a._child:
        p, b = a._child.split(":")
        print(json.dumps(run_case(p, int(b), a.device, warmup, repeats, a.threads)))
        return
    rows = []
    print("machine:", machine(), "(the parent; each case runs in its own process with the threads in column thr)")
    print(f"{'preset':6s} {'batch':>5s} {'device':6s} {'thr':>3s} {'params':>11s} {'GFLOP':>8s} {'median ms':>10s} "
          f"{'min ms':>9s} {'GFLOP/s':>8s} {'peak MiB':>9s}")
    for p in a.presets:
        for b in a.batches:
            cmd = [sys.executable, __file__, "--_child", f"{p}:{b}", "--device", a.device,
                   "--warmup", str(warmup), "--repeats", str(repeats)] + (["--threads", str(a.threads)] if a.threads else [])
            env = {**os.environ, "MALLOC_MMAP_THRESHOLD_": "65536"}
            out = subprocess.run(cmd, capture_output=True, text=True, env=env)
            if out.returncode != 0:
                print(f"{p} batch {b}: FAILED\n{out.stderr[-2000:]}"); continue
            r = json.loads(out.stdout.strip().splitlines()[-1]); rows.append(r)
            print(f"{p:6s} {b:5d} {a.device:6s} {r['threads']:3d} {r['params']:11,d} {r['gflop']:8.3f} {r['ms']:10.2f} "
                  f"{r['ms_min']:9.2f} {r['gflop'] / (r['ms_min'] / 1e3):8.1f} {r['peak_mib']:9.1f}")
    summary = "; ".join(f"{r['preset']} b{r['batch']} {r['ms']:.1f} ms {r['peak_mib']:.0f} MiB" for r in rows)
    print(f"bench_model ({a.device}, {'quick' if a.quick else 'full'}): {summary}")


if __name__ == "__main__":
    main()
