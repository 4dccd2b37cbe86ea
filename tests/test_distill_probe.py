"The distillation probe's target: one student DDIM step from x_t must land where the teacher's two steps land."

import torch

from longdancediff.config import Config
from longdancediff.model import Denoiser, example_inputs
from longdancediff.diffusion import NoiseSchedule, ddim_step, ddim_timesteps
from script_module import load_script



def probe(): return load_script("benchmarks/experiments/distill_probe.py")


def setup(seed=0):
    torch.manual_seed(seed)
    c = Config.from_preset("toy", T=1000)
    teacher = Denoiser(c).eval()
    music, past, x, _ = example_inputs(c, 4, seed=seed)
    return c, teacher, NoiseSchedule(c.T, c.schedule), music, past, x


def target_of(mod, teacher, sched, grid, music, past, x, t):
    after = dict(zip(grid.tolist(), grid[1:].tolist() + [-1]))
    x2, t2 = mod.two_steps(teacher, sched, after, music, past, x, t)
    return mod.student_target(sched, x, t, x2, t2)[0], x2, t2


@torch.no_grad()
def test_one_student_step_lands_on_the_teachers_two():
    mod = probe()
    c, teacher, sched, music, past, x = setup()
    grid = ddim_timesteps(c.T, 50)
    t = grid[::2][torch.tensor([0, 5, 12, 20])]                  # student steps, high to low noise
    target, x2, t2 = target_of(mod, teacher, sched, grid, music, past, x, t)
    torch.testing.assert_close(ddim_step(sched, target, x, t, t2), x2, atol=2e-5, rtol=1e-4)
    assert (t2 == grid[::2][torch.tensor([1, 6, 13, 21])]).all()    # two teacher steps = the next student step


@torch.no_grad()
def test_at_the_end_the_target_is_the_teachers_result():
    mod = probe()
    c, teacher, sched, music, past, x = setup(1)
    grid = ddim_timesteps(c.T, 50)
    t = grid[-2:-1].repeat(4)                                      # the last student step: t -> 0 -> the end
    target, x2, t2 = target_of(mod, teacher, sched, grid, music, past, x, t)
    assert (t2 == -1).all()
    torch.testing.assert_close(target, x2)


def test_landing_coef_at_the_end_is_the_clean_sample():
    mod = probe()
    sched = NoiseSchedule(1000, "cosine")
    a, s = mod.landing_coef(sched, torch.tensor([-1, 0, 999]))
    assert a[0].item() == 1 and s[0].item() == 0
    assert 0 < s[1].item() < 0.05 and a[2].item() < 0.05          # almost clean at t = 0, almost noise at T - 1
