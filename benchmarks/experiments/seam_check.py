#!/usr/bin/env python
"""The seam, one chunk at a time: does a model return a nearly clean input, and does its first frame follow the past?

On windows of a dataset's split (real pasts and their music, as training cuts them), for each checkpoint:

* **Fidelity at low noise.** The true future noised to step t (t = 0, 10, 50, 200) and given to the network: the RMS
  distance of its clean-future prediction x0 from the truth, in normalized units, and in physical units (mean joint
  position error and root error, cm, through forward kinematics). A denoiser that cannot hand back a nearly clean
  input cannot continue a past smoothly either.
* **The seam jump.** One chunk sampled from each window's past and music with the model's defaults (sampler, steps,
  guidance, or `--guidance`): the mean joint speed from the last past frame to the first generated frame (m/s),
  against the speed between the chunk's other frames and the truth's speed over the same frame.

Means with 95 % t-intervals over the windows (`evaluate.mean_interval`).

    python benchmarks/experiments/seam_check.py longdancediff/assets/demo.pt runs/anchor_s0 --data toy_data
    python benchmarks/experiments/seam_check.py runs/demo --data toy_data --windows 4 --steps 2      # seconds
"""
import argparse, sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # benchmarks/: bench_common, the shared helpers
from bench_common import machine, run_start, store_result
from longdancediff.cli import _threads
from longdancediff.diffusion import NoiseSchedule, q_sample
from longdancediff.evaluate import mean_interval
from longdancediff.model import sample_future
from longdancediff.sampling import decode_chunk, load_dance_model
from longdancediff.windows import DanceWindows

NOISE_STEPS = (0, 10, 50, 200)


def windows(dm, data: Path, split: str, n: int) -> dict:
    "`n` windows spread evenly over the split: music `(n, M, Dm)`, past `(n, P, D)`, future `(n, F, D)`, normalized."
    c = dm.config
    ds = DanceWindows(data, split, music_len=c.music_len, past_len=c.past_len, future_len=c.future_len,
                      stride=c.stride, music_align=c.music_align, feature_set=c.feature_set,
                      motion_norm=dm.motion_norm, music_norm=dm.music_norm, progress=False)
    idx = np.unique(np.linspace(0, len(ds) - 1, n).round().astype(int))
    items = [ds[int(i)] for i in idx]
    return {k: torch.stack([it[k] for it in items]).float() for k in ("music", "past", "future")}


def speeds(joints: np.ndarray, fps: float) -> np.ndarray:
    "Mean joint speed (m/s) between consecutive frames of `(B, T, 24, 3)`: `(B, T - 1)`."
    return np.linalg.norm(np.diff(joints, axis=1), axis=-1).mean(-1) * fps


@torch.no_grad()
def fidelity(dm, w: dict, t: int, seed: int = 0) -> dict:
    "Distance of x0 from the truth when the network gets the true future noised to step `t`."
    c, model = dm.config, dm.model
    sched = NoiseSchedule(c.T, c.schedule)
    g = torch.Generator().manual_seed(seed)
    tt = torch.full((len(w["future"]),), t, dtype=torch.long)
    noisy, _ = q_sample(sched, w["future"], tt, generator=g)
    x0 = model(w["music"], w["past"], noisy, tt, music_mask=torch.ones(len(tt), dtype=torch.bool))
    _, tr_p, j_p = decode_chunk(x0, dm.motion_norm)
    _, tr_t, j_t = decode_chunk(w["future"], dm.motion_norm)
    return dict(t=t, rms=((x0 - w["future"]) ** 2).mean((1, 2)).sqrt().numpy(),
                joint_cm=100 * np.linalg.norm(j_p - j_t, axis=-1).mean((1, 2)),
                root_cm=100 * np.linalg.norm(tr_p - tr_t, axis=-1).mean(1))


@torch.no_grad()
def seam(dm, w: dict, guidance: float | None, steps: int | None, seed: int = 0) -> dict:
    "One sampled chunk after each past: speed into its first frame, between its other frames, and the truth's."
    c = dm.config
    x = sample_future(dm.model, w["music"], w["past"], guidance_weight=guidance, steps=steps,
                      generator=torch.Generator().manual_seed(seed))
    _, _, j_past = decode_chunk(w["past"][:, -2:], dm.motion_norm)
    _, _, j_gen = decode_chunk(x, dm.motion_norm)
    _, _, j_true = decode_chunk(w["future"], dm.motion_norm)
    gen = speeds(np.concatenate([j_past[:, -1:], j_gen], 1), c.fps)
    true = speeds(np.concatenate([j_past[:, -1:], j_true], 1), c.fps)
    return dict(first=gen[:, 0], inside=gen[:, 1:].mean(1), truth_first=true[:, 0], truth_inside=true[:, 1:].mean(1),
                past=speeds(j_past, c.fps)[:, 0])


def ci(x) -> list:
    m, h = mean_interval(list(map(float, x)))
    return [m, h]


def check(path: Path, data: Path, split: str, n: int, guidance, steps) -> dict:
    dm = load_dance_model(path)
    w = windows(dm, data, split, n)
    fid = [fidelity(dm, w, t) for t in NOISE_STEPS]
    s = seam(dm, w, guidance, steps)
    c = dm.config
    return dict(checkpoint=str(path), readout=c.readout, preset=c.preset, windows=len(w["past"]),
                guidance=c.guidance_weight if guidance is None else guidance,
                steps=c.sample_steps if steps is None else steps,
                fidelity=[dict(t=f["t"], **{k: ci(f[k]) for k in ("rms", "joint_cm", "root_cm")}) for f in fid],
                seam={k: ci(v) for k, v in s.items()})


def show(r: dict):
    fmt = lambda v, nd=2: f"{v[0]:.{nd}f} ± {v[1]:.{nd}f}"
    print(f"\n{r['checkpoint']}  (readout {r['readout']}, {r['windows']} windows, guidance {r['guidance']:g}, "
          f"{r['steps']} steps)")
    for f in r["fidelity"]:
        print(f"  x0 at t = {f['t']:>3d}: rms {fmt(f['rms'], 3)} (normalized), joints {fmt(f['joint_cm'])} cm, "
              f"root {fmt(f['root_cm'])} cm")
    s = r["seam"]
    print(f"  seam: into the first frame {fmt(s['first'])} m/s, between the others {fmt(s['inside'])} m/s; "
          f"the truth {fmt(s['truth_first'])} and {fmt(s['truth_inside'])} m/s; the past's last step {fmt(s['past'])} m/s")


def main(argv=None):
    argv = sys.argv[1:] if argv is None else list(argv)
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("checkpoints", nargs="+", type=Path, help="checkpoint files or run directories")
    ap.add_argument("--data", type=Path, required=True, help="dataset directory (the toy dataset or AIST++)")
    ap.add_argument("--split", default="val", help="split the windows come from (default val)")
    ap.add_argument("--windows", type=int, default=32, help="windows, spread evenly over the split (default 32)")
    ap.add_argument("--guidance", type=float, help="guidance weight of the sampled chunk (default: the model's)")
    ap.add_argument("--steps", type=int, help="sampling steps (default: the model's)")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    ap.add_argument("--out", help="store the results as JSON here")
    a = ap.parse_args(argv)
    if a.windows < 2: ap.error("--windows: at least 2 (an interval needs two)")
    _threads(a.threads)
    start = run_start()
    print("machine:", machine(), flush=True)
    rows = []
    for p in a.checkpoints:
        rows.append(check(p, a.data, a.split, a.windows, a.guidance, a.steps))
        show(rows[-1])
    if a.out:
        store_result(a.out, dict(data=str(a.data), split=a.split, rows=rows), start, argv, __file__)
        print("wrote", a.out)


if __name__ == "__main__":
    sys.exit(main())
