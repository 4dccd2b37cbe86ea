#!/usr/bin/env python
"""Can one round of progressive distillation halve the sampler's steps? A probe on the full-attention demo model.

Progressive distillation (Salimans & Ho, 2022) trains a student whose single DDIM step does what two steps of its
teacher do. Here the teacher is the full-attention demo model (benchmarks/models/demo_full.pt, every step a full pass)
with its own guidance (w = 2.5), on a 50-step DDIM grid; the student starts as a copy of it and is trained for the
25-step grid made of every second teacher step.

For a noised training window x_t at a student step t, the teacher takes its two DDIM steps t -> t' -> t'' and lands
on x_t''. The student's target is the clean prediction that takes x_t to that same x_t'' in one DDIM step:

    x0_target = (x_t'' - (s'' / s_t) x_t) / (a'' - (s'' / s_t) a_t)        a = sqrt(abar), s = sqrt(1 - abar)

(at the end of the grid, t'' = -1: a'' = 1, s'' = 0 and the target is x_t'' itself). The loss is the squared
error of the student's one-step landing point against the teacher's, (a'' - (s''/s_t) a_t)^2 |x0 - x0_target|^2,
normalized by the mean weight over the batch. The student is guided like its teacher (its conditional and
unconditional predictions blended at w), so at the start it is the teacher, and it runs without dropout: the
targets are deterministic, and dropout's own noise is many times the correction the student has to learn.

The measure: for `--eval` validation windows, one chunk from the same starting noise, the root-mean-square distance
to the teacher's 50-step result (normalized units) of
  - the teacher on the 25-step DDIM grid that `generate(steps=25)` uses (evenly spaced, down to t = 0),
  - the teacher on the student's grid (every second step of the 50-step grid; the student before training),
  - the student after training (its EMA weights),
each the mean over the windows with a 95 % t interval, and the paired difference student - teacher on the student's
grid. One training run per learning rate: a demonstration, not a study.

    longdancediff make-toy-data toy_data --n 64 --seconds 30 --seed 0      # the demo model's dataset
    python benchmarks/experiments/distill_probe.py --data toy_data                     # about 12 minutes on one thread

The result is written to benchmarks/results/distill_probe.json.
"""
import argparse, copy, json, shlex, sys, time
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # benchmarks/: bench_common, the shared helpers
from bench_common import DEMO_FULL, DEMO_FULL_NAME, command_line, machine, run_start, store_result
from longdancediff.checkpoints import load_model
from longdancediff.diffusion import NoiseSchedule, q_sample, ddim_step, ddim_timesteps, sample_loop
from longdancediff.train import build_datasets

OUT = Path(__file__).resolve().parents[1] / "results" / "distill_probe.json"


def landing_coef(sched: NoiseSchedule, t: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    "sqrt(abar_t) and sqrt(1 - abar_t) `(B, 1, 1)` for steps `t` `(B,)`; t = -1 (the end) gives (1, 0)."
    abar = torch.where(t >= 0, sched.alphas_cumprod[t.clamp(min=0)].float(), torch.ones(len(t)))
    return abar.sqrt()[:, None, None], (1 - abar).clamp(min=0).sqrt()[:, None, None]


def two_steps(teacher, sched, after: dict, music, past, x, t):
    """The teacher's two DDIM steps from `x` `(B, F, D)` at `t` `(B,)`: the landing point x_t'' and t'' `(B,)`.
    `after[s]` is the grid's step after s (-1 after the last)."""
    t1 = torch.tensor([after[int(s)] for s in t])
    x1 = ddim_step(sched, teacher.guided(music, past, x, t), x, t, t1)
    t2 = torch.tensor([after[int(s)] for s in t1])
    return ddim_step(sched, teacher.guided(music, past, x1, t1), x1, t1, t2), t2


def student_target(sched, x, t, x2, t2) -> tuple[torch.Tensor, torch.Tensor]:
    """The clean prediction `(B, F, D)` whose one DDIM step takes `x` at `t` to `x2` at `t2`, and the weight
    a'' - (s''/s_t) a_t `(B, 1, 1)` that turns an error in it into an error of the landing point."""
    a, s = landing_coef(sched, t)
    a2, s2 = landing_coef(sched, t2)
    w = a2 - s2 / s * a
    return (x2 - s2 / s * x) / w, w


def distill(teacher, sched, train_ds, steps: int, lr: float, batch: int = 32, seed: int = 0, ema_decay: float = 0.99):
    "One round: a student for every second step of the teacher's 50-step grid, trained `steps` steps; its EMA copy and the losses."
    grid = ddim_timesteps(sched.T, 50)
    after = dict(zip(grid.tolist(), grid[1:].tolist() + [-1]))
    sgrid = grid[::2]
    student = copy.deepcopy(teacher).eval()                       # no dropout: see the notes
    for p in student.parameters(): p.requires_grad_(True)
    ema = copy.deepcopy(student)
    opt = torch.optim.Adam(student.parameters(), lr=lr)
    g = torch.Generator().manual_seed(seed)
    loader, losses = DataLoader(train_ds, batch_size=batch, shuffle=True, drop_last=True, generator=g), []
    it = iter(loader)
    from tqdm.auto import tqdm
    for _ in tqdm(range(steps), desc=f"distill lr={lr:g}", mininterval=5):
        try: b = next(it)
        except StopIteration: it = iter(loader); b = next(it)
        t = sgrid[torch.randint(0, len(sgrid), (batch,), generator=g)]
        x, _ = q_sample(sched, b["future"], t, torch.randn(b["future"].shape, generator=g))
        with torch.no_grad(): x2, t2 = two_steps(teacher, sched, after, b["music"], b["past"], x, t)
        target, w = student_target(sched, x, t, x2, t2)
        loss = (w * (student.guided(b["music"], b["past"], x, t) - target)).square().mean() / w.square().mean()
        opt.zero_grad(); loss.backward()
        torch.nn.utils.clip_grad_norm_(student.parameters(), 1.0); opt.step()
        with torch.no_grad():
            for pe, ps in zip(ema.parameters(), student.parameters()): pe.lerp_(ps, 1 - ema_decay)
        losses.append(loss.item())
    return ema.eval(), losses, sgrid


@torch.no_grad()
def on_grid(net, sched, grid: torch.Tensor, music, past, x):
    "DDIM from `x` over the decreasing steps `grid`, then to the end, with `net.guided` as the denoiser."
    for t, s in zip(grid.tolist(), grid[1:].tolist() + [-1]):
        tb = torch.full((len(x),), t)
        x = ddim_step(sched, net.guided(music, past, x, tb), x, tb, torch.full((len(x),), s))
    return x


def interval(v: np.ndarray) -> dict:
    from longdancediff.evaluate import mean_interval
    m, hw = mean_interval(v)
    return dict(mean=m, lo=m - hw, hi=m + hw)


def fmt(v: dict) -> str: return f"{v['mean']:.4f} [{v['lo']:.4f}, {v['hi']:.4f}]"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, required=True, help="the toy dataset the demo model was trained on")
    ap.add_argument("--steps", type=int, default=300, help="training steps of the round")
    ap.add_argument("--lrs", default="1e-4,3e-5", help="learning rates, one training run each")
    ap.add_argument("--eval", type=int, default=128, help="validation windows of the measure")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", type=Path, default=OUT)
    a = ap.parse_args(argv)
    start = run_start()
    torch.set_num_threads(a.threads)
    teacher, config, norm = load_model(DEMO_FULL)
    for p in teacher.parameters(): p.requires_grad_(False)
    sched = NoiseSchedule(config.T, config.schedule)
    train_ds, val_ds, _ = build_datasets(config, a.data, normalizer=norm)
    if val_ds is None: raise SystemExit(f"{a.data}: no validation split to measure on")
    g = torch.Generator().manual_seed(1)
    vb = next(iter(DataLoader(val_ds, batch_size=a.eval, shuffle=True, generator=g)))
    m, p = vb["music"], vb["past"]
    xT = torch.randn(vb["future"].shape, generator=torch.Generator().manual_seed(2))
    ref = sample_loop(lambda x, t: teacher.guided(m, p, x, t), sched, xT.shape, steps=50, x_T=xT)
    rms = lambda y: (y - ref).square().mean((1, 2)).sqrt().numpy()
    grid = ddim_timesteps(config.T, 50)
    plain = rms(on_grid(teacher, sched, ddim_timesteps(config.T, 25), m, p, xT))
    before = rms(on_grid(teacher, sched, grid[::2], m, p, xT))
    res = dict(command=command_line(argv, __file__),
               machine=machine(),
               teacher=f"{DEMO_FULL_NAME}, DDIM 50, guidance w = {config.guidance_weight:g}",
               windows=a.eval, steps=a.steps, teacher_25=interval(plain), teacher_on_student_grid=interval(before), runs={})
    print(f"rms to the teacher's 50-step chunk over {a.eval} validation windows (mean [95 % interval]):")
    print(f"  teacher, DDIM 25 (evenly spaced)      {fmt(res['teacher_25'])}")
    print(f"  teacher on the student's grid         {fmt(res['teacher_on_student_grid'])}")
    for lr in (float(v) for v in a.lrs.split(",")):
        t0 = time.perf_counter()
        student, losses, sgrid = distill(teacher, sched, train_ds, a.steps, lr)
        after = rms(on_grid(student, sched, sgrid, m, p, xT))
        run = dict(wall_s=time.perf_counter() - t0, loss_first_50=float(np.mean(losses[:50])), loss_last_50=float(np.mean(losses[-50:])),
                   student=interval(after), student_minus_before=interval(after - before))
        res["runs"][f"{lr:g}"] = run
        print(f"  student, lr {lr:g}, {a.steps} steps      {fmt(run['student'])}; paired change {fmt(run['student_minus_before'])}; "
              f"loss {run['loss_first_50']:.4f} -> {run['loss_last_50']:.4f} ({run['wall_s']:.0f} s)", flush=True)
    store_result(a.out, res, start, argv, __file__)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
