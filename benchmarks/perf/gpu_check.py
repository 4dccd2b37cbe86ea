#!/usr/bin/env python
"""One short, prepared check of the CUDA path: does training and sampling on a GPU give what the CPU gives, and how
fast is it. Made to finish in a few minutes on one GPU, so that it can run whenever a GPU is at hand.

Sections (each prints its figures as soon as it ends, and `--out` is rewritten after each, so a section that fails
loses nothing before it; a section that raises is recorded with its traceback and the run goes on):
  [machine]  the GPU (name, compute capability, memory), torch, CUDA, cuDNN, whether it has bfloat16, and the
             `torch.backends` settings that training and sampling run under (`model.backend_policy`) and torch's own.
  [train]    the same toy-preset run (synthetic windows, fixed seeds) trained for a few steps on the CPU, on the GPU in
             float32 and on the GPU under bfloat16 autocast: the largest relative difference of the logged loss from the
             CPU's, step by step. Then the GPU run's checkpoint loaded on the CPU and on the GPU: their predictions on
             one batch, compared.
  [sample]   the bundled demo model makes the same 2 s dance (same music, seed and starting noise, which is drawn on
             the CPU) on the CPU, on the GPU in float32 and on the GPU in bfloat16: the largest distance of a joint
             from where it is in the CPU's dance, in metres (the GPU's wall times after one untimed warm-up dance).
  [throughput]  `bench_train.py`'s cases on the GPU: examples per second at the demo and paper presets, float32 and
             bfloat16, each in a fresh process, with the peak GPU memory.
  [speed]    a 20 s paper-preset dance (untrained weights: speed only): one chunk of the default sampler (DDIM 50) timed
             on the GPU in float32 and bfloat16, full and prefix attention, and the whole dance once through
             `generate`; with --edge PATH, EDGE's DanceDecoder on the same GPU (its 7 windows batched, two forward
             passes a step, 50 steps) and the ratios.

A check passes when its difference is under the bound printed beside it: float32 on both sides is the same arithmetic
up to the order of the sums, bfloat16 keeps about 3 significant digits. The script exits with status 1 if a check
fails, and with 2 if a section raised.

    python benchmarks/perf/gpu_check.py                      # on cuda:0; about 3 minutes on one recent GPU
    python benchmarks/perf/gpu_check.py --edge PATH          # and EDGE's decoder (a Stanford-TML/EDGE checkout)
    python benchmarks/perf/gpu_check.py --device cpu --quick # the script itself, on the CPU (every comparison CPU vs CPU)
"""
import argparse, json, platform, sys, tempfile, time, traceback
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # benchmarks/: bench_common, the shared helpers
import bench_common, bench_speed, bench_train                       # noqa: E402  (the benchmarks' own helpers, from this folder)
from longdancediff.checkpoints import load_model     # noqa: E402
from longdancediff.cli import bundled_checkpoint, bundled_music
from longdancediff.model import Config, backend_policy, example_inputs, fast_bf16, float32_settings, resolve_precision
from longdancediff.music import music_features
from longdancediff.sampling import DanceModel, generate, load_dance_model, precision_context
from longdancediff.train import train

OUT = Path(__file__).resolve().parents[1] / "results" / "gpu_check.json"
# Bounds of the checks (relative for losses and predictions, metres for joints); see the docstring
BOUNDS = {"train fp32": 1e-3, "train bf16": 5e-2, "checkpoint": 1e-4, "sample fp32": 1e-3, "sample bf16": 0.05}


def sync(device: torch.device):
    if device.type == "cuda": torch.cuda.synchronize(device)


def machine(device: torch.device) -> dict:
    out = {"torch": torch.__version__, "cuda": torch.version.cuda, "python": platform.python_version(),
           "cpu": bench_common.machine(), "device": str(device)}
    if device.type == "cuda":
        p = torch.cuda.get_device_properties(device)
        out.update(gpu=p.name, capability=f"{p.major}.{p.minor}", memory_gib=round(p.total_memory / 2**30, 1),
                   gpus=torch.cuda.device_count(), cudnn=torch.backends.cudnn.version())
    out["bf16"] = fast_bf16(device)
    out["backends_torch"] = float32_settings()
    with backend_policy(): out["backends_training"] = float32_settings()
    return out


def toy_losses(device, precision: str, steps: int, out: Path) -> list[float]:
    "The logged loss of each step of a toy-preset run on synthetic windows, on `device` at `precision`."
    c = Config.from_preset("toy", steps=steps, log_every=1, ckpt_every=10**9, val_every=10**9)
    res = train(c, None, out, progress=False, device=str(device), datasets=bench_train.synthetic_data(c, c.batch_size * steps),
                precision=precision)
    return [r["loss"] for r in res.history]


def rel(a, b) -> float:
    "Largest relative difference of `a` from the reference `b` (arrays or tensors), against the reference's largest value."
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-12))


def rel_each(a, b) -> float:
    "Largest relative difference of `a[i]` from `b[i]`, each against its own reference value (the losses, step by step)."
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    return float((np.abs(a - b) / np.maximum(np.abs(b), 1e-12)).max())


def check_train(device, steps: int, tmp: Path) -> dict:
    cpu = toy_losses("cpu", "fp32", steps, tmp / "cpu")
    out = {"steps": steps, "loss_cpu": cpu}
    precisions = ["fp32"] + (["bf16"] if fast_bf16(device) else [])
    for p in precisions:
        dev = toy_losses(device, p, steps, tmp / f"dev_{p}")
        out[f"loss_{p}"], out[f"train {p}"] = dev, rel_each(dev, cpu)
    model_dev, config, _ = load_model(tmp / "dev_fp32", device=device)
    model_cpu, _, _ = load_model(tmp / "dev_fp32", device="cpu")
    inputs = example_inputs(config, 4)
    with torch.inference_mode(), backend_policy():              # float32 on the GPU too: no TF32 in the convolutions
        a = model_dev(*(x.to(device) for x in inputs)).cpu()
        b = model_cpu(*inputs)
    out["checkpoint"] = rel(a, b)
    return out


def check_sample(device, seconds: float) -> dict:
    "The bundled model's dance on the CPU and on `device` (fp32, and bf16 where it has it): joint differences in metres."
    dm = load_dance_model(bundled_checkpoint())
    f = music_features(bundled_music(), feature_set=dm.config.feature_set, duration=seconds + 5)
    dances, warm = {}, set()
    for name, dev, prec in [("cpu", "cpu", "fp32"), ("fp32", device, "fp32")] + ([("bf16", device, "bf16")] if fast_bf16(device) else []):
        dm = DanceModel(dm.model.to(dev), dm.motion_norm, dm.music_norm)
        if dev not in warm and torch.device(dev).type == "cuda":       # CUDA's start-up and kernel loading, untimed
            generate(dm, f, seconds=seconds, seed=0, precision=prec); warm.add(dev)
        t0 = time.perf_counter()
        dances[name] = generate(dm, f, seconds=seconds, seed=0, precision=prec).joints
        sync(torch.device(dev))
        dances[name + "_s"] = time.perf_counter() - t0
    out = {"seconds": seconds, **{f"wall_{k}_s": dances[k + "_s"] for k in ("cpu", "fp32", "bf16") if k in dances}}
    for k in ("fp32", "bf16"):
        if k in dances: out[f"sample {k}"] = float(np.linalg.norm(dances[k] - dances["cpu"], axis=-1).max())
    return out


def check_throughput(device, presets: list, quick: bool) -> list[dict]:
    steps = {"toy": 12, "demo": 4, "paper": 3} if quick else {"toy": 40, "demo": 20, "paper": 10}
    precisions = ["fp32"] + (["bf16"] if fast_bf16(device) else [])
    return [bench_train.run_case(p, steps[p], 1, str(device), None if device.type == "cuda" else 1, pr)
            for p in presets for pr in precisions]


def check_speed(device, edge, whole: bool) -> dict:
    on = lambda dm: DanceModel(dm.model.to(device), dm.motion_norm, dm.music_norm)
    n_chunks = int(bench_speed.DANCE_SECONDS * 60 // 20)
    precisions = ["fp32"] + (["bf16"] if fast_bf16(device) else [])
    nets = {"full": on(bench_speed.untrained("paper")), "prefix": on(bench_speed.untrained("paper", attention="prefix"))}
    out = {"chunks": n_chunks}
    for name, dm in nets.items():
        # a chunk ends by checking its result for NaN on the host, which waits for the GPU: the timing needs no sync
        for p in precisions: out[f"{name} {p} chunk_s"] = bench_speed.chunk_seconds(dm, 50, p, True)
    if whole:
        c = nets["full"].config
        out["full default dance_s"] = bench_speed.whole_dance(nets["full"], c.sampler, resolve_precision(c.sample_precision, device),
                                                              c.sample_steps, (c.sample_refresh, c.sample_refresh_late))
    if edge is not None:
        net, (x, cond, t) = bench_speed.edge_net(edge)
        net, x, cond, t = net.to(device), x.to(device), cond.to(device), t.to(device)
        for p in precisions:
            with precision_context(device, p), torch.inference_mode():
                net.guided_forward(x, cond, t, 2.0); sync(device)
                t0 = time.perf_counter()
                for _ in range(10): net.guided_forward(x, cond, t, 2.0)
                sync(device)
            out[f"edge {p} dance_s"] = 50 * (time.perf_counter() - t0) / 10
    return out


def line(failed: list, name: str, value: float, unit: str = ""):
    "Print one check beside its bound; add its name to `failed` when it is over."
    ok = value <= BOUNDS[name]
    if not ok: failed.append(name)
    print(f"  {name:12s} {value:10.2e}{unit}   bound {BOUNDS[name]:.0e}   {'pass' if ok else 'FAIL'}")


def show_machine(m: dict, failed: list):
    print(f"[machine] {m.get('gpu', m['cpu'])}" + (f", capability {m['capability']}, {m['memory_gib']} GiB, "
          f"{m['gpus']} GPU(s), cuDNN {m['cudnn']}" if "gpu" in m else "") +
          f"; torch {m['torch']}, CUDA {m['cuda']}; bfloat16 {'yes' if m['bf16'] else 'no'}")
    print(f"  training and sampling (backend_policy): {m['backends_training']}")
    print(f"  torch's own, outside them:              {m['backends_torch']}")


def show_train(tr: dict, failed: list):
    print(f"[train] toy preset, {tr['steps']} steps on synthetic windows: largest relative difference from the CPU's "
          f"(the loss, step by step; the checkpoint's predictions)")
    for k in ("train fp32", "train bf16", "checkpoint"):
        if k in tr: line(failed, k, tr[k])


def show_sample(sa: dict, failed: list):
    print(f"[sample] bundled demo model, a {sa['seconds']:g} s dance, seed 0: largest distance of a joint from the CPU's dance")
    for k in ("sample fp32", "sample bf16"):
        if k in sa: line(failed, k, sa[k], " m")
    print("  wall: " + ", ".join(f"{k[5:-2]} {v:.2f} s" for k, v in sa.items() if k.startswith("wall_")))


def show_throughput(rows: list, failed: list):
    print("[throughput] train() in a fresh process per case (bench_train.py)")
    for r in rows:
        print(f"  {r['preset']:6s} {r['precision']}: {r['examples_per_s']:8.1f} examples/s (batch {r['batch']}, {r['steps']} steps)"
              + (f", peak GPU memory {r['cuda_peak_mib']:.0f} MiB" if "cuda_peak_mib" in r else ""))


def show_speed(sp: dict, failed: list):
    n = sp["chunks"]
    print(f"[speed] paper preset, untrained weights, a 20 s dance = {n} chunks of DDIM 50 (one chunk timed, x {n}: extrapolated)")
    edge = {k.split()[1]: v for k, v in sp.items() if k.startswith("edge ")}
    for k, v in sp.items():
        if k.endswith("chunk_s"):
            name, p = k.split()[:2]
            print(f"  {name:6s} {p}: {v * 1e3:8.1f} ms a chunk -> {n * v:7.1f} s a dance"
                  + (f"; / EDGE {p} {n * v / edge[p]:.2f}" if p in edge else ""))
    if "full default dance_s" in sp: print(f"  the default's whole dance through generate, measured: {sp['full default dance_s']:.1f} s")
    for p, v in edge.items(): print(f"  EDGE {p}: {v:.1f} s a dance (10 steps timed, x 5)")


SHOW = {"machine": show_machine, "train": show_train, "sample": show_sample, "throughput": show_throughput, "speed": show_speed}


def show(name: str, value) -> list[str]:
    "Print one section (or the error it raised); return the names of its checks over their bounds."
    failed = []
    if isinstance(value, dict) and "error" in value: print(f"[{name}] ERROR: the section raised\n{value['error']}")
    else: SHOW[name](value, failed)
    return failed


def report(res: dict) -> list[str]:
    "Print every section of `res`; return the names of the checks over their bounds."
    return [k for name in SHOW if name in res for k in show(name, res[name])]


def save(res: dict, out: Path, start: dict, argv=None):
    "Write the result so far (each section as it ends) through the benchmarks' one writer."
    bench_common.store_result(out, res, start, argv, __file__)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--device", default="cuda", help="default cuda (cuda:0); cpu runs the script itself on the CPU")
    ap.add_argument("--edge", type=Path, help="an EDGE checkout (Stanford-TML/EDGE): time its DanceDecoder on the device too")
    ap.add_argument("--quick", action="store_true", help="fewer steps, no whole dance, demo preset only in [throughput]")
    ap.add_argument("--out", type=Path, default=OUT)
    a = ap.parse_args(argv)
    device = torch.device(a.device)
    if device.type == "cuda" and not torch.cuda.is_available():
        raise SystemExit(f"--device {a.device}: torch sees no CUDA GPU here (torch {torch.__version__}, CUDA build "
                         f"{torch.version.cuda}); use --device cpu to run the script on the CPU")
    if a.edge is not None and not (a.edge / "model" / "model.py").is_file():
        raise SystemExit(f"--edge {a.edge}: not an EDGE checkout (no model/model.py there)")
    if device.type == "cpu": torch.set_num_threads(1)
    start = bench_common.run_start()

    def train_section():
        with tempfile.TemporaryDirectory(prefix="ldd-gpu-check-") as tmp: return check_train(device, 3 if a.quick else 6, Path(tmp))
    sections = {"train": train_section,
                "sample": lambda: check_sample(device, 1.0 if a.quick else 2.0),
                "throughput": lambda: check_throughput(device, ["demo"] if a.quick else ["demo", "paper"], a.quick),
                "speed": lambda: check_speed(device, a.edge, whole=not a.quick)}
    t0 = time.perf_counter()
    res = {"command": bench_common.command_line(argv, __file__),
           "machine": machine(device), "failed": [], "errors": []}
    show("machine", res["machine"]); save(res, a.out, start, argv)
    for name, run in sections.items():
        try: res[name] = run()
        except Exception: res[name] = {"error": traceback.format_exc()}; res["errors"].append(name)
        res["failed"] += show(name, res[name])
        res["wall_s"] = time.perf_counter() - t0
        save(res, a.out, start, argv); sys.stdout.flush()
    failed, errors = res["failed"], res["errors"]
    print(f"{res['wall_s']:.0f} s; wrote {a.out}" + (f"; FAILED: {', '.join(failed)}" if failed else "")
          + (f"; sections that raised: {', '.join(errors)}" if errors else "") + ("" if failed or errors else "; every check passed"))
    return 2 if errors else 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
