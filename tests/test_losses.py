"""Loss tests with known answers, on motion made by the data module's encoder (the notebook 06_losses has more)."""
import math

import numpy as np
import pytest
import torch

from longdancediff.data import MotionRep, Normalizer, encode_motion
from longdancediff.losses import (recon_loss, position_loss, velocity_loss, rep_velocity_loss, contact_loss, motion_losses,
                                  motion_joints)
from longdancediff.model import Config
from longdancediff.skeleton import rest_joints

REP = MotionRep()


def walking(T=60, speed=0.6, seed=0):
    "Encoded motion `(T, 295)`: a body gliding forward at `speed` m/s with small random joint rotations."
    g = np.random.default_rng(seed)
    poses = (0.1 * g.standard_normal((1, 24, 3)) * np.ones((T, 1, 1))).astype(np.float32)
    trans = np.stack([np.zeros(T), np.full(T, 0.95), speed * np.arange(T) / 60.0], -1).astype(np.float32)
    return torch.as_tensor(encode_motion(poses, trans, fps=60.0))


def test_identical_motion_costs_nothing_but_planted_slides():
    x = walking()[None]
    assert recon_loss(x, x).item() == 0 and position_loss(x, x).item() == 0 and velocity_loss(x, x).item() == 0
    # gliding at 0.6 m/s: the encoder's contact labels (speed < 0.3 m/s) are all off, so no contact cost either
    assert REP.part(x, "contacts").sum().item() == 0 and contact_loss(x, x).item() == 0


def test_known_values_for_a_shift_and_a_drift():
    x = walking()[None]
    shifted = x.clone(); shifted[..., REP.slices["root"]] += torch.tensor([0.0, 0.0, 0.2])
    assert position_loss(shifted, x).item() == pytest.approx(0.04, rel=1e-5)
    assert velocity_loss(shifted, x).item() == pytest.approx(0.0, abs=1e-8)
    drift = x.clone(); drift[..., REP.slices["root"]] += 0.001 * torch.arange(60.0)[:, None] * torch.tensor([1.0, 0.0, 0.0])
    assert velocity_loss(drift, x).item() == pytest.approx(0.06 ** 2, rel=1e-4)          # 1 mm a frame = 0.06 m/s


def test_sliding_planted_foot_has_the_hand_computed_cost():
    T = 30
    J = torch.as_tensor(rest_joints()).expand(T, 24, 3).clone()
    labels = torch.zeros(T, 4); labels[:, 3] = 1.0                                         # right toes planted
    J[10:20, 11, 0] += torch.arange(1, 11) * 0.002                                         # slides 2 mm/frame, frames 10..19
    J[20:, 11, 0] += 0.02                                                                  # and stays there
    # every step ends at a planted frame; the 10 steps ending at frames 10..19 move 2 mm (0.12 m/s), the rest none
    moving = 10
    assert contact_loss(J, labels).item() == pytest.approx(moving * 0.12 ** 2 / ((T - 1) * 4), rel=1e-4)


def test_motion_losses_denormalize_for_the_perceptual_terms():
    x = torch.stack([walking(seed=s) for s in range(3)])
    norm = Normalizer.fit(x.reshape(-1, 295).numpy())
    xn = norm.normalize(x)
    shifted = x.clone(); shifted[..., REP.slices["root"]] += torch.tensor([0.1, 0.0, 0.0])
    terms = motion_losses(norm.normalize(shifted), xn, normalizer=norm)
    assert terms["pos"].item() == pytest.approx(0.01, rel=1e-4)                           # metres, not std units
    assert terms["recon"].item() == pytest.approx(((norm.normalize(shifted) - xn) ** 2).mean().item(), rel=1e-6)


def test_switch_m_off_keeps_the_terms_for_logging_only():
    x = walking()[None]
    p = (x + 0.01 * torch.randn_like(x)).requires_grad_()
    class Cfg: M = False; lambda_pos = lambda_vel = lambda_contact = lambda_mp = 1.0; fps = 60
    terms = motion_losses(p, x, config=Cfg())
    assert terms["loss"].item() == terms["recon"].item() and not terms["vel"].requires_grad
    terms["loss"].backward()
    assert torch.allclose(p.grad, 2 * (p - x).detach() / p.numel())                       # only the recon gradient


def test_shape_errors_are_clear():
    x = walking()[None]
    with pytest.raises(ValueError, match="differ in shape"): recon_loss(x, x[:, :10])
    with pytest.raises(ValueError, match="expected motion vectors"): position_loss(torch.zeros(1, 5, 7), torch.zeros(1, 5, 7))
    with pytest.raises(ValueError, match="do not match joints"): contact_loss(x, torch.zeros(1, 60, 3))


def test_rep_velocity_is_zero_for_identical_motion_and_for_offsets():
    x = walking()[None]
    assert rep_velocity_loss(x, x).item() == 0.0
    assert rep_velocity_loss(x + 5.0, x).item() == pytest.approx(0.0, abs=1e-10)     # a constant offset moves no difference
    assert rep_velocity_loss(x + 0.01 * torch.randn_like(x), x).item() > 0


def test_rep_velocity_known_value_for_a_constant_velocity_offset():
    x = torch.randn(3, 20, 295, generator=torch.Generator().manual_seed(0))
    a = 0.2
    ramp = a * torch.arange(20.0)[:, None]                                                # every number drifts a per frame
    assert rep_velocity_loss(x + ramp, x).item() == pytest.approx(a ** 2, rel=1e-5)
    one = torch.zeros(20, 295); one[:, 100] = ramp[:, 0]                                  # one channel of 295 drifts
    assert rep_velocity_loss(x + one, x).item() == pytest.approx(a ** 2 / 295, rel=1e-5)
    # frame t+1 minus frame t: a jump between two frames costs one step, not two
    jump = torch.zeros(20, 295); jump[10:] = 1.0
    assert rep_velocity_loss(x + jump, x).item() == pytest.approx(1.0 / 19, rel=1e-5)


def test_rep_velocity_shape_errors():
    x = torch.zeros(2, 20, 295)
    with pytest.raises(ValueError, match="differ in shape"): rep_velocity_loss(x, x[:, :10])
    with pytest.raises(ValueError, match="at least 2 frames"): rep_velocity_loss(x[:, :1], x[:, :1])
    with pytest.raises(ValueError, match="at least 2 frames"): rep_velocity_loss(torch.zeros(5), torch.zeros(5))
    with pytest.raises(TypeError, match="must be tensors"): rep_velocity_loss(x.numpy(), x)


def test_motion_losses_follow_vel_space():
    x = torch.stack([walking(seed=s) for s in range(2)])
    norm = Normalizer.fit(x.reshape(-1, 295).numpy())
    xn = norm.normalize(x)
    pn = xn + 0.05 * torch.randn(xn.shape, generator=torch.Generator().manual_seed(1))
    rep_cfg, fk_cfg = Config.from_preset("toy"), Config.from_preset("toy", vel_space="fk", lambda_vel=0.01)
    assert rep_cfg.vel_space == "rep" and Config().vel_space == "rep" and Config.from_preset("demo").vel_space == "fk"
    rt, ft = motion_losses(pn, xn, config=rep_cfg, normalizer=norm), motion_losses(pn, xn, config=fk_cfg, normalizer=norm)
    assert rt["vel"].item() == pytest.approx(rep_velocity_loss(pn, xn).item(), rel=1e-6)            # normalized space
    assert ft["vel"].item() == pytest.approx(velocity_loss(norm.denormalize(pn), x).item(), rel=1e-4)  # FK joints, m/s
    for t, c in ((rt, rep_cfg), (ft, fk_cfg)):
        assert t["mp"].item() == pytest.approx(c.lambda_pos * t["pos"].item() + c.lambda_vel * t["vel"].item()
                                               + c.lambda_contact * t["contact"].item(), rel=1e-5)
    assert rt["pos"].item() == pytest.approx(ft["pos"].item(), rel=1e-6)                          # only the velocity differs

