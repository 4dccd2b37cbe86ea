"""Tests of longdancediff.diffusion, .model and .gtm beyond the notebooks (the config's own tests are in test_config.py):
shapes of every module at the toy and paper presets, learning (overfitting one batch), sampling, the ablation switches,
classifier-free guidance, checkpoints, and torch.compile against eager."""
import os
from pathlib import Path
import shutil

import pytest
import torch
import torch.nn.functional as F

from longdancediff.diffusion import (NoiseSchedule, make_betas, q_sample, q_posterior, partial_noising, ddpm_step,
                                     ddim_step, ddim_timesteps, predict_eps, sample_loop)
from longdancediff.gtm import GTM, TRAJ_DIM, trajectory_columns, root_trajectory
from longdancediff.config import Config
from longdancediff.model import (Denoiser, FrameEmbedding, TimestepEmbedding, SelfAttention, Block,
                                 sinusoidal, count_parameters, forward_flops, measured_flops, sample_future)

PRESET_NAMES = ("toy", "paper")


@pytest.fixture(autouse=True)
def one_thread():
    "Toy sizes run much faster on one thread on a shared CPU; restore the setting afterwards."
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def inputs(c: Config, B: int = 2, seed: int = 0):
    g = torch.Generator().manual_seed(seed)
    return (torch.randn(B, c.music_len, c.music_dim, generator=g), torch.randn(B, c.past_len, c.motion_dim, generator=g),
            torch.randn(B, c.future_len, c.motion_dim, generator=g), torch.randint(0, c.T, (B,), generator=g))


@pytest.fixture(scope="module")
def paper_model():
    torch.manual_seed(0)
    return Denoiser(Config.from_preset("paper")).eval()


# ---------------------------------------------------------------- diffusion
@pytest.mark.parametrize("schedule", ["linear", "cosine"])
@pytest.mark.parametrize("T", [1, 2, 100, 1000])
def test_schedule_tensors(schedule, T):
    s = NoiseSchedule(T, schedule)
    for name in ("betas", "alphas", "alphas_cumprod", "alphas_cumprod_prev", "log_alphas_cumprod",
                 "sqrt_alphas_cumprod", "sqrt_one_minus_alphas_cumprod", "posterior_variance",
                 "posterior_log_variance", "posterior_coef_x0", "posterior_coef_xt"):
        v = getattr(s, name)
        assert v.shape == (T,) and v.dtype == torch.float32 and torch.isfinite(v).all(), name
    assert (s.betas > 0).all() and (s.betas < 1).all()
    assert len(s.state_dict()) == 0                                  # nothing goes into checkpoints
    if T >= 100: assert s.alphas_cumprod[-1] < 1e-3


def test_make_betas_errors():
    with pytest.raises(ValueError, match=r"T must be an integer in \[1, 10000\], got 0"): make_betas(0)
    with pytest.raises(ValueError, match="unknown noise schedule"): make_betas(10, "sigmoid")


@pytest.mark.parametrize("name", PRESET_NAMES)
def test_diffusion_shapes(name):
    c = Config.from_preset(name)
    s = NoiseSchedule(c.T, c.schedule)
    music, past, future, t = inputs(c, 3)
    m2, p2, ft, noise = partial_noising(s, music, past, future, t)
    assert m2 is music and p2 is past and ft.shape == future.shape == noise.shape
    test_ab = s.sqrt_alphas_cumprod[t][:, None, None]
    torch.testing.assert_close(ft, test_ab * future + s.sqrt_one_minus_alphas_cumprod[t][:, None, None] * noise)
    mean, var = q_posterior(s, future, ft, t)
    assert mean.shape == future.shape and var.shape == (3, 1, 1)
    assert ddpm_step(s, future, ft, t).shape == future.shape
    assert ddim_step(s, future, ft, t, (t - 5).clamp(min=-1)).shape == future.shape
    torch.testing.assert_close(predict_eps(s, future, ft, t), noise, atol=2e-3, rtol=1e-3)


def test_partial_noising_errors():
    s = NoiseSchedule(10)
    with pytest.raises(ValueError, match="batch sizes differ"):
        partial_noising(s, torch.randn(2, 4, 3), torch.randn(3, 4, 5), torch.randn(2, 2, 5), torch.tensor([1, 2]))
    with pytest.raises(ValueError, match="numbers per frame"):
        partial_noising(s, torch.randn(2, 4, 3), torch.randn(2, 4, 5), torch.randn(2, 2, 6), torch.tensor([1, 2]))
    with pytest.raises(ValueError, match=r"\[0, 9\]"): q_sample(s, torch.randn(1, 3), torch.tensor([10]))
    with pytest.raises(ValueError, match="t_prev < t"):
        ddim_step(s, torch.zeros(1, 3), torch.zeros(1, 3), torch.tensor([3]), torch.tensor([3]))


@pytest.mark.parametrize("schedule", ["linear", "cosine"])
@pytest.mark.parametrize("sampler,steps", [("ddpm", None), ("ddim", 1), ("ddim", 13), ("ddim", 100), ("dpm++", 1), ("dpm++", 13), ("dpm++", 100)])
def test_reverse_with_true_x0_recovers_it(schedule, sampler, steps):
    s = NoiseSchedule(100, schedule)
    x0 = torch.randn(1, 10, 295, generator=torch.Generator().manual_seed(0))
    out = sample_loop(lambda x, t: x0.expand(len(x), -1, -1), s, (3, 10, 295), sampler=sampler, steps=steps,
                      generator=torch.Generator().manual_seed(1))
    torch.testing.assert_close(out, x0.expand(3, -1, -1), atol=1e-5, rtol=1e-5)


def test_ddim_is_deterministic_and_ddpm_is_not():
    s = NoiseSchedule(50)
    f = lambda x, t: 0.5 * x                                          # any deterministic "network"
    xT = torch.randn(2, 4, 7)
    a = sample_loop(f, s, (2, 4, 7), "ddim", 10, x_T=xT, generator=torch.Generator().manual_seed(0))
    b = sample_loop(f, s, (2, 4, 7), "ddim", 10, x_T=xT, generator=torch.Generator().manual_seed(1))
    torch.testing.assert_close(a, b)
    a = sample_loop(f, s, (2, 4, 7), "ddpm", x_T=xT, generator=torch.Generator().manual_seed(0))
    b = sample_loop(f, s, (2, 4, 7), "ddpm", x_T=xT, generator=torch.Generator().manual_seed(1))
    assert (a - b).abs().max() > 1e-3


def test_sample_loop_errors():
    s = NoiseSchedule(20)
    with pytest.raises(ValueError, match="DDPM sampler runs all"): sample_loop(lambda x, t: x, s, (1, 2), "ddpm", 5)
    with pytest.raises(ValueError, match="sampler must be one of ddim, ddpm, dpm"): sample_loop(lambda x, t: x, s, (1, 2), "euler")
    with pytest.raises(ValueError, match=r"\[1, 20\]"): ddim_timesteps(20, 21)


def test_ddim_timesteps_cover_ends():
    for T in (1, 7, 100, 1000):
        for n in {min(T, k) for k in (1, 2, 3, 50)} | {T}:
            ts = ddim_timesteps(T, n)
            assert len(ts) == n and ts[0] == T - 1 and (n == 1 or ts[-1] == 0)
            assert (ts[1:] < ts[:-1]).all()


# ---------------------------------------------------------------- modules
@pytest.mark.parametrize("name", PRESET_NAMES)
def test_module_shapes(name):
    c = Config.from_preset(name)
    B, L, d = 2, c.n_tokens, c.d_model
    assert FrameEmbedding(c.music_dim, d, c.embed_kernel)(torch.randn(B, c.music_len, c.music_dim)).shape == (B, c.music_len, d)
    assert FrameEmbedding(c.motion_dim, d, c.embed_kernel)(torch.randn(B, c.past_len, c.motion_dim)).shape == (B, c.past_len, d)
    assert TimestepEmbedding(d)(torch.tensor([0, c.T - 1])).shape == (B, d)
    assert sinusoidal(torch.arange(L), d).shape == (L, d)
    x = torch.randn(B, L, d)
    assert SelfAttention(d, c.n_heads)(x).shape == (B, L, d)
    traj = torch.randn(B, c.future_len, TRAJ_DIM)
    assert Block(d, c.n_heads, c.ff_dim, gtm=True)(x, traj).shape == (B, L, d)
    assert Block(d, c.n_heads, c.ff_dim, gtm=False)(x).shape == (B, L, d)
    assert GTM(d)(torch.randn(B, c.future_len, d), traj).shape == (B, c.future_len, d)
    assert root_trajectory(torch.randn(B, c.future_len, c.motion_dim)).shape == (B, c.future_len, TRAJ_DIM)


def test_denoiser_shapes_toy():
    c = Config.from_preset("toy")
    for kw in ({}, dict(S=False), dict(G=False), dict(t_embed="token"), dict(S=False, G=False, t_embed="token"),
               dict(attention="prefix"), dict(attention="prefix", S=False, G=False)):
        m = Denoiser(c.replace(**kw)).eval()
        with torch.no_grad(): out = m(*inputs(c, 3), return_features=True)
        assert out["x0"].shape == (3, c.future_len, c.motion_dim), kw
        assert out["music"].shape == (3, c.music_len, c.d_model)
        assert out["past"].shape == (3, c.past_len, c.d_model) and out["future"].shape == (3, c.future_len, c.d_model)


def test_denoiser_shapes_paper(paper_model):
    c = paper_model.config
    with torch.no_grad(): out = paper_model(*inputs(c, 1), return_features=True)
    assert out["x0"].shape == (1, 20, 295) and out["past"].shape == (1, 120, 512) and out["future"].shape == (1, 20, 512)
    assert torch.isfinite(out["x0"]).all()
    assert 15e6 < count_parameters(paper_model) < 25e6


def test_features_match_output():
    torch.manual_seed(0)
    c = Config.from_preset("toy")
    m = Denoiser(c).eval()
    x = inputs(c)
    with torch.no_grad():
        feats = m(*x, return_features=True)
        torch.testing.assert_close(feats["x0"], m(*x))
        torch.testing.assert_close(m.head(feats["future"]), feats["x0"])


def test_input_errors():
    c = Config.from_preset("toy")
    m = Denoiser(c)
    music, past, fut, t = inputs(c)
    with pytest.raises(ValueError, match=r"past must have shape \(B, 30, 295\)"): m(music, past[:, :5], fut, t)
    with pytest.raises(ValueError, match="noisy_future"): m(music, past, fut[..., :100], t)
    with pytest.raises(ValueError, match="batch sizes differ"): m(music, past, fut, t[:1])
    with pytest.raises(ValueError, match="disagree"): GTM(8)(torch.randn(2, 5, 8), torch.randn(2, 4, TRAJ_DIM))
    with pytest.raises(ValueError, match="expected 295"): root_trajectory(torch.randn(2, 5, 10))


# ---------------------------------------------------------------- behaviour: attention, switches, GTM, guidance
def test_full_attention_future_sees_everything():
    "Every input part influences the prediction (no mask, all tokens attend to all)."
    torch.manual_seed(0)
    c = Config.from_preset("toy")
    m = Denoiser(c).eval()
    music, past, fut, t = inputs(c)
    music.requires_grad_(); past.requires_grad_(); fut.requires_grad_()
    m(music, past, fut, t).sum().backward()
    for x in (music, past, fut):
        per_frame = x.grad.abs().sum(-1)                              # (B, L)
        assert (per_frame > 0).all()                                   # even the first music frame matters


def test_shared_embedding_switch():
    c = Config.from_preset("toy")
    m = Denoiser(c)
    assert m.embed_past is m.embed_future
    names = [n for n, _ in m.named_parameters()]
    assert not any("past_embed" in n or "future_embed" in n for n in names)
    m2 = Denoiser(c.replace(S=False))
    assert m2.embed_past is not m2.embed_future
    assert count_parameters(m2) - count_parameters(m) == sum(p.numel() for p in m.motion_embed.parameters())


def _isolated_gtm_model(G: bool, scale: float):
    torch.manual_seed(0)
    m = Denoiser(Config.from_preset("toy", G=G)).eval()
    with torch.no_grad():
        m.embed_future.weight[:, trajectory_columns()] = 0
        for g in m.gtm_layers(): g.to_gamma.weight.normal_(0, scale); g.to_beta.weight.normal_(0, scale)
    return m


def test_gtm_acts_only_when_on():
    c = Config.from_preset("toy")
    music, past, fut, t = inputs(c)
    fut2 = fut.clone(); fut2[..., trajectory_columns()] += 1.0
    other = fut.clone(); other[..., 0] += 1.0                          # a non-trajectory channel
    with torch.no_grad():
        on = _isolated_gtm_model(True, 0.2)
        assert (on(music, past, fut2, t) - on(music, past, fut, t)).abs().max() > 1e-3
        ident = _isolated_gtm_model(True, 0.0)
        torch.testing.assert_close(ident(music, past, fut2, t), ident(music, past, fut, t), atol=0, rtol=0)
        off = _isolated_gtm_model(False, 0.0)
        assert off.gtm_layers() == [] and not any("gtm" in n for n, _ in off.named_parameters())
        torch.testing.assert_close(off(music, past, fut2, t), off(music, past, fut, t), atol=0, rtol=0)
        assert (off(music, past, other, t) - off(music, past, fut, t)).abs().max() > 1e-4   # the model still works


def test_gtm_identity_at_init_but_learns():
    g = GTM(16)
    f, r = torch.randn(2, 5, 16), torch.randn(2, 5, TRAJ_DIM)
    torch.testing.assert_close(g(f, r), f, atol=0, rtol=0)
    g(f, r).pow(2).sum().backward()
    assert g.to_gamma.weight.grad.abs().sum() > 0 and g.to_beta.weight.grad.abs().sum() > 0


def test_gtm_changes_only_future_tokens():
    "With G on, the trajectory modulates future tokens only: music/past features before the first block's attention."
    torch.manual_seed(0)
    c = Config.from_preset("toy", n_layers=1)
    m = _isolated_gtm_model(True, 0.2)
    blk = m.blocks[0]
    x, traj = torch.randn(2, c.n_tokens, c.d_model), torch.randn(2, c.future_len, TRAJ_DIM)
    with torch.no_grad():
        a, b = blk(x, traj), blk(x, traj + 1)
    torch.testing.assert_close(a[:, :-c.future_len], b[:, :-c.future_len], atol=0, rtol=0)
    assert (a[:, -c.future_len:] - b[:, -c.future_len:]).abs().max() > 1e-4


def test_music_mask_and_drop():
    torch.manual_seed(0)
    c = Config.from_preset("toy", cond_drop_prob=0.5)
    m = Denoiser(c).eval()
    music, past, fut, t = inputs(c, 4)
    keep = torch.tensor([True, False, True, False])
    with torch.no_grad():
        a = m(music, past, fut, t, music_mask=keep)
        b = m(torch.randn_like(music), past, fut, t, music_mask=keep)
        full = m(music, past, fut, t)
    torch.testing.assert_close(a[~keep], b[~keep])                    # dropped: music is ignored
    torch.testing.assert_close(a[keep], full[keep])                    # kept: same as unmasked
    assert (a[keep] - b[keep]).abs().max() > 1e-4
    mask = m.drop_mask(20000, generator=torch.Generator().manual_seed(0))
    assert abs((~mask).float().mean().item() - 0.5) < 0.02
    m.train()                                                          # training mode draws a mask by itself
    torch.manual_seed(1)
    with torch.no_grad(): outs = [m(music, past, fut, t) for _ in range(2)]
    assert (outs[0] - outs[1]).abs().max() > 0


def test_guidance():
    torch.manual_seed(0)
    c = Config.from_preset("toy", cond_drop_prob=0.1)
    m = Denoiser(c).eval()
    music, past, fut, t = inputs(c)
    with torch.no_grad():
        cond = m(music, past, fut, t)
        unc = m(music, past, fut, t, music_mask=torch.zeros(2, dtype=torch.bool))
        torch.testing.assert_close(m.guided(music, past, fut, t, 1.0), cond)
        torch.testing.assert_close(m.guided(music, past, fut, t, 0.0), unc, atol=1e-5, rtol=1e-5)
        torch.testing.assert_close(m.guided(music, past, fut, t, 3.0), unc + 3 * (cond - unc), atol=1e-5, rtol=1e-5)
    with pytest.raises(ValueError, match="cond_drop_prob > 0"):
        Denoiser(Config.from_preset("toy")).guided(music, past, fut, t, 2.0)


@pytest.mark.parametrize("align", ["end", "start", "center"])
def test_aligned_music_reaches_the_motion_token_of_its_frame(align):
    from longdancediff.windows import music_span
    torch.manual_seed(0)
    c = Config.from_preset("toy", aligned_music=True, embed_kernel=1, music_align=align, cond_drop_prob=0.1, dropout=0.0)
    m = Denoiser(c).eval()
    music, past, fut, t = inputs(c, 3)
    a, _ = music_span(0, c.music_len, c.past_len, c.future_len, align)
    with torch.no_grad():
        feats = m(music, past, fut, t, return_features=True)
        for frame in (-c.past_len, -1, 0, c.future_len - 1):          # first and last past frame, first and last future frame
            mu = music.clone(); mu[:, frame - a] += 1.0
            emb = torch.cat(m.music_to_motion(m.music_embed(mu)), 1) - torch.cat(m.music_to_motion(m.music_embed(music)), 1)
            got = emb.abs().sum(-1).gt(0)                                  # (B, P + F): which motion tokens changed
            assert got.any(0).nonzero().flatten().tolist() == [frame + c.past_len]
        off = torch.zeros(3, dtype=torch.bool)
        torch.testing.assert_close(m(music, past, fut, t, music_mask=off), m(music * 3 + 1, past, fut, t, music_mask=off))
        plain = Denoiser(c.replace(aligned_music=False)).eval()
        assert set(m.state_dict()) - set(plain.state_dict()) == {"music_to_motion.weight", "music_to_motion.bias"}
    assert feats["x0"].shape == (3, c.future_len, c.motion_dim)
    with pytest.raises(ValueError, match="aligned_music needs music for every motion frame"):
        Config.from_preset("toy", aligned_music=True, music_len=39)
    Config.from_preset("toy", aligned_music=True, music_len=40)            # exactly past + future is enough


# ---------------------------------------------------------------- learning and sampling
@pytest.mark.parametrize("kw", [{}, dict(S=False, G=False), dict(t_embed="token"), dict(attention="prefix")])
def test_overfit_one_batch(kw):
    torch.manual_seed(0)
    c = Config.from_preset("toy", **kw)
    m = Denoiser(c).train()
    s = NoiseSchedule(c.T, c.schedule)
    music, past, fut, t = inputs(c, 8, seed=1)
    noisy, _ = q_sample(s, fut, t, generator=torch.Generator().manual_seed(2))
    opt = torch.optim.Adam(m.parameters(), lr=1e-3)
    losses = []
    for _ in range(50):
        loss = F.mse_loss(m(music, past, noisy, t), fut)
        opt.zero_grad(); loss.backward(); opt.step(); losses.append(loss.item())
    assert losses[-1] < 0.5 * losses[0], (losses[0], losses[-1])
    assert all(torch.isfinite(p.grad).all() for p in m.parameters() if p.grad is not None)


@pytest.mark.parametrize("sampler,steps", [("ddim", None), ("ddim", 3), ("ddpm", None)])
def test_sample_future(sampler, steps):
    torch.manual_seed(0)
    c = Config.from_preset("toy", cond_drop_prob=0.2, guidance_weight=2.0)
    m = Denoiser(c).train()
    music, past, _, _ = inputs(c, 3)
    out = sample_future(m, music, past, sampler=sampler, steps=steps, generator=torch.Generator().manual_seed(0))
    assert out.shape == (3, c.future_len, c.motion_dim) and torch.isfinite(out).all()
    assert m.training                                                  # mode restored
    if sampler == "ddim":                                              # deterministic given x_T
        xT = torch.randn(3, c.future_len, c.motion_dim)
        a = sample_future(m, music, past, sampler=sampler, steps=steps, x_T=xT)
        b = sample_future(m, music, past, sampler=sampler, steps=steps, x_T=xT)
        torch.testing.assert_close(a, b)


def test_sample_future_paper_preset_one_step(paper_model):
    c = paper_model.config
    music, past, _, _ = inputs(c, 1)
    out = sample_future(paper_model, music, past, steps=1)
    assert out.shape == (1, 20, 295) and torch.isfinite(out).all()
    with pytest.raises(ValueError, match="T=100"):
        sample_future(paper_model, music, past, sched=NoiseSchedule(100))


# ---------------------------------------------------------------- cost accounting, checkpoints, compile
@pytest.mark.parametrize("kw", [{}, dict(G=False), dict(t_embed="token"), dict(S=False), dict(aligned_music=True),
                                dict(attention="prefix"), dict(attention="prefix", G=False, aligned_music=True)])
def test_flop_count_matches_torch(kw):
    c = Config.from_preset("toy", **kw)
    m = Denoiser(c)
    assert measured_flops(m, batch=2) == forward_flops(c, batch=2)


def test_state_dict_roundtrip(tmp_path):
    torch.manual_seed(0)
    c = Config.from_preset("toy", S=False)
    m = Denoiser(c).eval()
    path = tmp_path / "m.pt"
    torch.save({"config": c.to_dict(), "model": m.state_dict()}, path)
    ck = torch.load(path, weights_only=True)
    m2 = Denoiser(Config.from_dict(ck["config"])).eval()
    m2.load_state_dict(ck["model"])
    x = inputs(c)
    with torch.no_grad(): torch.testing.assert_close(m(*x), m2(*x), atol=0, rtol=0)
    with pytest.raises(RuntimeError):                                   # S on has a different layout
        Denoiser(c.replace(S=True)).load_state_dict(ck["model"])


def test_eval_is_deterministic_with_dropout():
    torch.manual_seed(0)
    c = Config.from_preset("toy", dropout=0.3)
    m = Denoiser(c)
    x = inputs(c)
    m.eval()
    with torch.no_grad(): torch.testing.assert_close(m(*x), m(*x), atol=0, rtol=0)
    m.train()
    with torch.no_grad(): assert (m(*x) - m(*x)).abs().max() > 0


def _compile_or_skip(m, backend):
    try:
        cm = torch.compile(m, backend=backend)
        return cm
    except Exception as e:                                              # pragma: no cover
        pytest.skip(f"torch.compile(backend={backend!r}) unavailable: {e}")


@pytest.mark.parametrize("backend", ["aot_eager", "inductor"])
def test_compile_matches_eager(backend):
    "aot_eager (graph capture, no code generation) always; inductor (real code generation) on request: it takes minutes."
    if backend == "inductor":
        if not (os.environ.get("LDD_COMPILE") == "1" or os.environ.get("LDD_FULL") == "1"):
            pytest.skip("inductor compilation takes ~1-2 min on a CPU; set LDD_COMPILE=1 (or LDD_FULL=1) to run it")
        if shutil.which("g++") is None and shutil.which("c++") is None:
            pytest.skip("torch.compile's inductor backend needs a C++ compiler on CPU; none found")
    torch.manual_seed(0)
    c = Config.from_preset("toy")
    m = Denoiser(c).eval()
    x = inputs(c)
    with torch.no_grad():
        ref = m(*x)
        cm = _compile_or_skip(m, backend)
        try:
            out = cm(*x)
        except Exception as e:
            if backend == "inductor": pytest.skip(f"inductor failed to compile on this machine: {type(e).__name__}: {e}")
            raise
    torch.testing.assert_close(out, ref, atol=1e-4, rtol=1e-4)


# ---------------------------------------------------------------- hostile input
NAN, INF = float("nan"), float("inf")


def test_config_size_estimate_is_close_to_the_denoiser():
    "The config's size check estimates the weights from the widths alone; at the paper preset it is within 1 %."
    from longdancediff.config import _n_weights
    for c in (Config.from_preset("paper"), Config.from_preset("toy", S=False, G=False)):
        n = count_parameters(Denoiser(c))
        assert abs(_n_weights(c) - n) < 0.1 * n
    n = count_parameters(Denoiser(Config()))
    assert abs(_n_weights(Config()) - n) < 0.01 * n


def test_denoiser_accepts_numpy_and_any_float_dtype():
    import numpy as np
    c = Config.from_preset("toy"); m = Denoiser(c).eval()
    music, past, fut, t = inputs(c)
    with torch.no_grad():
        ref = m(music, past, fut, t)
        for conv in (lambda x: x.double(), lambda x: x.double().numpy(), lambda x: x.numpy().astype(np.float32)):
            torch.testing.assert_close(m(conv(music), conv(past), conv(fut), t), ref, atol=1e-5, rtol=0)
        assert m(music.half(), past.half(), fut.half(), t).dtype == torch.float32


@pytest.mark.parametrize("bad,message", [
    (dict(music=torch.zeros(2, 60, 15)), r"music must have shape \(B, 60, 16\), got \(2, 60, 15\)"),
    (dict(past=torch.zeros(2, 30)), r"past must have shape \(B, 30, 295\)"),
    (dict(noisy_future=torch.full((2, 10, 295), NAN)), "noisy_future contains NaN or inf"),
    (dict(music=torch.full((2, 60, 16), INF)), "music contains NaN or inf"),
    (dict(t=torch.tensor([0, 100])), r"t must hold diffusion steps in \[0, 99\]"),
    (dict(t=torch.tensor([0.0, NAN])), "t must hold diffusion steps"),
    (dict(t=torch.tensor([[0, 1]])), "t must have shape"),
])
def test_denoiser_refuses_bad_inputs_by_name(bad, message):
    c = Config.from_preset("toy"); m = Denoiser(c).eval()
    args = dict(zip(("music", "past", "noisy_future", "t"), inputs(c)))
    with torch.no_grad(), pytest.raises(ValueError, match=message): m(**{**args, **bad})


def test_denoiser_refuses_non_arrays_and_bad_guidance():
    c = Config.from_preset("toy", cond_drop_prob=0.1); m = Denoiser(c).eval()
    music, past, fut, t = inputs(c)
    with pytest.raises(TypeError, match="music must be a real tensor or array"): m(music.tolist(), past, fut, t)
    with pytest.raises(TypeError, match="past must be a real tensor"): m(music, past.bool(), fut, t)
    for w in (NAN, INF, -0.5, 51):
        with pytest.raises(ValueError, match="guidance_weight must be a finite number in"): m.guided(music, past, fut, t, w)
    with pytest.raises(ValueError, match="eta must be"): sample_future(m, music, past, eta=NAN)


def test_diffusion_refuses_bad_settings():
    s = NoiseSchedule(20)
    den = lambda x, t: torch.zeros_like(x)
    with pytest.raises(ValueError, match=r"eta must be a finite number in \[0, 1\]"): sample_loop(den, s, (1, 2), eta=NAN)
    with pytest.raises(ValueError, match="eta must be"): sample_loop(den, s, (1, 2), eta=1.5)
    with pytest.raises(ValueError, match="steps must be an integer"): sample_loop(den, s, (1, 2), steps=2.5)
    with pytest.raises(ValueError, match="steps must be an integer"): sample_loop(den, s, (1, 2), steps=0)
    with pytest.raises(ValueError, match=r"x_T has shape \(3, 2\)"): sample_loop(den, s, (1, 2), x_T=torch.zeros(3, 2))
    with pytest.raises(FloatingPointError, match="NaN or inf"): sample_loop(lambda x, t: x * NAN, s, (1, 2), steps=3)
    with pytest.raises(ValueError, match="eta must be"): ddim_step(s, torch.zeros(1, 2), torch.zeros(1, 2), torch.tensor([5]), torch.tensor([4]), eta=INF)
    with pytest.raises(ValueError, match="T must be an integer"): NoiseSchedule(10**8)
    with pytest.raises(ValueError, match="T must be an integer"): NoiseSchedule(2.5)


def test_masks_must_match_the_batch():
    c = Config.from_preset("toy", cond_drop_prob=0.1); m = Denoiser(c).eval()
    music, past, fut, t = inputs(c)
    with torch.no_grad():
        with pytest.raises(ValueError, match=r"music_mask must have shape \(B,\) = \(2,\), got \(3,\)"):
            m(music, past, fut, t, music_mask=torch.ones(3, dtype=torch.bool))


# ---------------------------------------------------------------- embedding padding, velocity space, old checkpoints
@pytest.mark.parametrize("kernel", [3, 5])
def test_replicate_padding_keeps_a_constant_window_constant(kernel):
    "A window that stands still: replicate padding gives the same token at the ends as inside; zeros does not."
    frame = torch.randn(1, 1, 12, generator=torch.Generator().manual_seed(0))
    still = frame.expand(2, 20, 12)
    for padding in ("replicate", "zeros"):
        torch.manual_seed(0)
        e = FrameEmbedding(12, 16, kernel, padding)
        assert e.conv.padding_mode == padding
        with torch.no_grad(): tok = e(still)
        assert tok.shape == (2, 20, 16)
        r = kernel // 2
        inner = tok[:, r:-r]
        assert torch.allclose(inner, tok[:, 10:11].expand_as(inner), atol=1e-6)         # the interior is constant either way
        ends = tok[:, [0, -1]]
        same = torch.allclose(ends, tok[:, 10:11].expand_as(ends), atol=1e-6)
        assert same == (padding == "replicate"), padding


def test_embed_padding_reaches_every_embedding_and_keeps_the_weights():
    c = Config.from_preset("toy", embed_padding="replicate")
    for kw in ({}, dict(S=False)):
        m = Denoiser(c.replace(**kw))
        embeds = [mod for mod in m.modules() if isinstance(mod, FrameEmbedding)]
        assert len(embeds) == (2 if c.replace(**kw).S else 3)
        assert all(e.conv.padding_mode == "replicate" for e in embeds)
    z, r = Denoiser(c.replace(embed_padding="zeros")), Denoiser(c)
    assert {k: v.shape for k, v in z.state_dict().items()} == {k: v.shape for k, v in r.state_dict().items()}
    r.load_state_dict(z.state_dict())                                   # same weights; only the padding differs
    mu, pa, fu, t = inputs(c)
    with torch.no_grad(): assert not torch.allclose(r.eval()(mu, pa, fu, t), z.eval()(mu, pa, fu, t))
    with pytest.raises(ValueError, match="padding must be one of"): FrameEmbedding(4, 8, 3, "reflect")
    with pytest.raises(ValueError, match="embed_padding must be one of"): Config.from_preset("toy", embed_padding="circular")
    with pytest.raises(ValueError, match="vel_space must be one of"): Config.from_preset("toy", vel_space="xyz")


FULL_DEMO = Path(__file__).resolve().parents[1] / "benchmarks" / "models" / "demo_full.pt"   # stored before several fields existed


def test_full_attention_demo_checkpoint_loads_as_zeros_fk_and_samples_as_before():
    from longdancediff.checkpoints import load_model
    torch.manual_seed(0)
    m, c, _ = load_model(FULL_DEMO)
    assert c.attention == "full"
    assert (c.embed_padding, c.vel_space, c.embed_kernel) == ("zeros", "fk", 1)
    assert all(e.conv.padding_mode == "zeros" for e in m.modules() if isinstance(e, FrameEmbedding))
    g = torch.Generator().manual_seed(3)
    mu, pa = torch.randn(2, c.music_len, c.music_dim, generator=g), torch.randn(2, c.past_len, c.motion_dim, generator=g)
    out = sample_future(m, mu, pa, generator=torch.Generator().manual_seed(7))
    assert out.shape == (2, c.future_len, c.motion_dim) and bool(torch.isfinite(out).all())
    # the same sample as before embed_padding and vel_space existed (recorded with that version of the package)
    assert out.abs().sum().item() == pytest.approx(2879.1765, rel=1e-4)
    assert out[0, 0, :4].tolist() == pytest.approx([0.418318, -0.003713, 0.159421, 0.024563], abs=1e-4)


# ---------------------------------------------------------------- reuse over the steps of a chunk (sampling speed)

def test_attention_with_fewer_queries_is_the_tail_of_the_full_answer():
    torch.manual_seed(0)
    att, blk = SelfAttention(32, 4).eval(), Block(32, 4, 64, gtm=True).eval()
    x, traj = torch.randn(2, 30, 32), torch.randn(2, 6, TRAJ_DIM)
    with torch.no_grad():
        assert (att(x, queries=7) - att(x)[:, -7:]).abs().max() <= 1e-6
        assert (blk(x, traj, queries=6) - blk(x, traj)[:, -6:]).abs().max() <= 1e-6
        assert blk(x, traj, queries=6).shape == (2, 6, 32)


@pytest.mark.parametrize("kw", [dict(), dict(aligned_music=True), dict(t_embed="token"), dict(S=False, G=False),
                                dict(attention="prefix"), dict(attention="prefix", aligned_music=True, G=False)])
def test_condition_then_predict_equals_forward(kw):
    torch.manual_seed(0)
    c = Config.from_preset("toy", cond_drop_prob=0.1, **kw)
    m = Denoiser(c).eval()
    g = torch.Generator().manual_seed(1)
    mu, pa, fu = torch.randn(3, c.music_len, c.music_dim, generator=g), torch.randn(3, c.past_len, c.motion_dim, generator=g), \
        torch.randn(3, c.future_len, c.motion_dim, generator=g)
    t = torch.tensor([0, 40, c.T - 1])
    mask = torch.tensor([True, False, True])
    with torch.no_grad():
        ref = m(mu, pa, fu, t, music_mask=mask)
        cond = m.condition(mu, pa, music_mask=mask)
        assert (m.predict(cond, fu, t) - ref).abs().max() <= 1e-6
        assert (m.predict(cond, fu, t, future_only=True) - ref).abs().max() <= 1e-6
        feats, ref_f = m.predict(cond, fu, t, return_features=True, future_only=True), m(mu, pa, fu, t, music_mask=mask, return_features=True)
        assert all((feats[k] - ref_f[k]).abs().max() <= 1e-6 for k in ("x0", "music", "past", "future"))
        for w in (1.0, 0.0, 3.0):
            f = m.conditioned(mu, pa, w)
            for tt in (t, t.flip(0)):                             # the same condition serves every step
                assert (f(fu, tt) - m.guided(mu, pa, fu, tt, w)).abs().max() <= 1e-6


def test_training_forward_is_unchanged_by_the_split():
    "In training mode the random masks and dropout are drawn in the same order as before: two identical runs agree."
    torch.manual_seed(0)
    c = Config.from_preset("toy", cond_drop_prob=0.5, dropout=0.1)
    m = Denoiser(c).train()
    args = [a for a in __import__("longdancediff.model", fromlist=["example_inputs"]).example_inputs(c, 8)]
    torch.manual_seed(5); a = m(*args)
    torch.manual_seed(5); b = m(*args)
    assert torch.equal(a, b)
    torch.manual_seed(5); assert not torch.equal(a, m(*args, music_mask=torch.ones(8, dtype=torch.bool)))


def test_condition_and_conditioned_refuse_bad_input():
    c = Config.from_preset("toy")
    m = Denoiser(c).eval()
    mu, pa = torch.randn(2, c.music_len, c.music_dim), torch.randn(2, c.past_len, c.motion_dim)
    with pytest.raises(ValueError, match="music must have shape"): m.condition(mu[:, :3], pa)
    with pytest.raises(ValueError, match="past must have shape"): m.condition(mu, pa[..., :4])
    with pytest.raises(ValueError, match="batch sizes differ"): m.condition(mu, pa[:1])
    with pytest.raises(TypeError, match="past must be a real tensor"): m.condition(mu, [1, 2])
    with pytest.raises(ValueError, match="contains NaN"): m.condition(mu * float("nan"), pa)
    with pytest.raises(ValueError, match="cond_drop_prob > 0"): m.conditioned(mu, pa, 2.0)
    with pytest.raises(ValueError, match="guidance_weight must be"): m.conditioned(mu, pa, -1.0)
    with pytest.raises(ValueError, match="music_mask must have shape"): m.condition(mu, pa, music_mask=torch.ones(3, dtype=torch.bool))


def test_attention_goes_through_the_fused_entry_point(monkeypatch):
    "Every block calls torch's scaled_dot_product_attention (flash / fused CPU kernels), never a hand-made softmax."
    calls = []
    orig = F.scaled_dot_product_attention
    monkeypatch.setattr(F, "scaled_dot_product_attention", lambda *a, **k: calls.append(a[0].shape) or orig(*a, **k))
    c = Config.from_preset("toy")
    m = Denoiser(c).eval()
    from longdancediff.model import example_inputs
    mu, pa, fu, t = example_inputs(c, 2)
    with torch.no_grad(): m.conditioned(mu, pa)(fu, t)
    H, dh = c.n_heads, c.d_model // c.n_heads
    assert calls == [(2, H, c.n_tokens, dh)] * (c.n_layers - 1) + [(2, H, c.future_len, dh)]   # the last block asks with the future only


# --- Table 2's letters, validation by kind, stored configs, renamed weights, attention maps

from longdancediff.config import SWITCHES
from longdancediff.model import upgrade_state_dict, attention_maps, example_inputs


def test_full_attention_demo_config_holds_letters_and_loads():
    ck = torch.load(FULL_DEMO, weights_only=True)
    assert set(SWITCHES) <= set(ck["config"])                                          # the letters, as stored then
    c = Config.from_stored(ck["config"])
    assert (c.perceptual_losses, c.gtm, c.shared_embedding, c.mi) == tuple(ck["config"][k] for k in "MGSI")
    m = Denoiser(c); m.load_state_dict(ck["model"])                                      # every weight name as stored


def test_bundled_demo_checkpoint_is_the_demo_preset():
    from longdancediff.cli import _asset, DEMO_CHECKPOINT
    from longdancediff.checkpoints import load_model
    m, c, _ = load_model(_asset(DEMO_CHECKPOINT))
    assert c == Config.from_preset("demo")                     # `train --preset demo` (seed 0) makes this model again


def test_old_separate_embedding_names_load():
    c = Config.from_preset("toy", S=False)
    m = Denoiser(c)
    old = {k.replace("motion_embed.past_frames.", "past_embed_.").replace("motion_embed.future_frames.", "future_embed_."): v
           for k, v in m.state_dict().items()}
    assert any(k.startswith("past_embed_.") for k in old)
    assert upgrade_state_dict(old).keys() == m.state_dict().keys()
    fresh = Denoiser(c); fresh.load_state_dict(old)
    assert all(torch.equal(a, b) for a, b in zip(fresh.state_dict().values(), m.state_dict().values()))


@pytest.mark.parametrize("kw", [{}, dict(t_embed="token", gtm=False)])
def test_attention_maps_are_the_weights_the_blocks_use(kw):
    torch.manual_seed(0)
    c = Config.from_preset("toy", **kw)
    m = Denoiser(c).train()
    mu, pa, fu, t = example_inputs(c, 2)
    A = attention_maps(m, mu, pa, fu, t)
    assert m.training                                                   # mode restored
    assert A.shape == (c.n_layers, 2, c.n_heads, c.n_tokens, c.n_tokens)
    torch.testing.assert_close(A.sum(-1), torch.ones(A.shape[:-1]))
    m.eval()
    seen = []
    hooks = [b.attn.register_forward_hook(lambda mod, a, out: seen.append((mod, a[0], out))) for b in m.blocks]
    with torch.no_grad(): m(mu, pa, fu, t)
    for h in hooks: h.remove()
    for l, (attn, x, out) in enumerate(seen):
        B, L, d = x.shape
        v = attn.heads(x)[2]
        torch.testing.assert_close(attn.out((A[l] @ v).transpose(1, 2).reshape(B, L, d)), out, atol=1e-5, rtol=1e-4)
    masked = attention_maps(m, mu, pa, fu, t, music_mask=torch.zeros(2, dtype=torch.bool))
    assert not torch.allclose(masked, A)                                # the null music changes what is attended to


@pytest.mark.parametrize("schedule", ["linear", "cosine"])
def test_dpm_solver_lands_closer_to_the_ode_solution_than_ddim(schedule):
    "Gaussian data N(mu, s^2): the exact x0 predictor is known, and so is where the probability-flow ODE carries x_T."
    from longdancediff.diffusion import dpm_solver_step
    s = NoiseSchedule(1000, schedule)
    mu, sd = -0.3, 0.5
    ab = s.alphas_cumprod
    def x0(x, t):
        a = ab[t].reshape(-1, 1)
        return mu + a.sqrt() * sd**2 / (a * sd**2 + 1 - a) * (x - a.sqrt() * mu)
    xT = torch.randn(512, 1, generator=torch.Generator().manual_seed(3))
    exact = mu + sd * (xT - ab[-1].sqrt() * mu) / (ab[-1] * sd**2 + 1 - ab[-1]).sqrt()
    err = lambda smp, n: (sample_loop(x0, s, xT.shape, smp, n, x_T=xT) - exact).abs().mean().item()
    for n in (10, 20, 40):
        assert err("dpm++", n) < err("ddim", n) / (1 if n == 10 else 2), (n, err("dpm++", n), err("ddim", n))
    assert err("dpm++", 40) < err("dpm++", 20) < err("dpm++", 10)               # it converges
    with pytest.raises(ValueError, match="t_before > t"):
        dpm_solver_step(s, xT, xT, torch.tensor([5]), torch.tensor([2]), xT, torch.tensor([5]))


# ---------------------------------------------------------------- keeping the music and past states between steps
@pytest.mark.parametrize("kw", [dict(), dict(aligned_music=True, cond_drop_prob=0.1), dict(G=False, shared_embedding=False)])
def test_future_tokens_alone_reproduce_the_prediction_from_their_own_memory(kw):
    "With the keys and values kept from the same input, the 20 future tokens alone give what the whole pass gives."
    torch.manual_seed(0)
    c = Config.from_preset("toy", **kw)
    m = Denoiser(c).eval()
    mu, pa, fu, t = example_inputs(c, 3)
    with torch.no_grad():
        cond, kept = m.condition(mu, pa), []
        x0 = m.predict(cond, fu, t, keep=kept)
        assert len(kept) == c.n_layers and kept[0].shape == (2, 3, c.n_heads, c.n_tokens, c.d_model // c.n_heads)
        torch.testing.assert_close(m.predict_future(cond, kept, fu, t), x0, atol=1e-5, rtol=1e-5)
        other = m.predict_future(cond, kept, fu.flip(0), t)               # stale memory: close, but not the same
        assert not torch.allclose(other, m.predict(cond, fu.flip(0), t), atol=1e-5)


@pytest.mark.parametrize("guidance", [1.0, 2.0])
def test_refresh_makes_full_passes_at_every_kth_call_and_at_t0(guidance):
    torch.manual_seed(0)
    c = Config.from_preset("toy", cond_drop_prob=0.1)
    m = Denoiser(c).eval()
    mu, pa, fu, _ = example_inputs(c, 2)
    full, spy = [], m.predict
    m.predict = lambda *a, **k: (full.append(len(a[1])), spy(*a, **k))[1]
    ts = [90, 80, 70, 60, 50, 40, 30, 0]
    with torch.no_grad():
        exact, approx = m.conditioned(mu, pa, guidance), m.conditioned(mu, pa, guidance, refresh=3)
        full.clear(); e = [exact(fu, torch.full((2,), s)) for s in ts]
        assert len(full) == len(ts)
        full.clear(); a = [approx(fu, torch.full((2,), s)) for s in ts]
    assert len(full) == 4 and set(full) == {2 * (2 if guidance != 1 else 1)}      # calls 0, 3, 6 and t = 0
    for i, (x, y) in enumerate(zip(a, e)):
        same = torch.allclose(x, y, atol=1e-5)
        assert same == (i in (0, 3, 6, 7)), i                      # the others use keys and values of an older t


def test_refresh_is_refused_where_it_cannot_work():
    c = Config.from_preset("toy")
    m = Denoiser(c).eval()
    mu, pa, fu, t = example_inputs(c)
    with pytest.raises(ValueError, match="needs reuse=True"): m.conditioned(mu, pa, refresh=2, reuse=False)
    with pytest.raises(ValueError, match="refresh must be"): m.conditioned(mu, pa, refresh=0)
    with pytest.raises(ValueError, match="t_embed='add'"): Denoiser(c.replace(t_embed="token")).conditioned(mu, pa, refresh=2)
    with pytest.raises(ValueError, match="need t_embed='add'"): Config.from_preset("toy", t_embed="token", sample_refresh=2)
    with pytest.raises(ValueError, match="refresh_late must be"): m.conditioned(mu, pa, refresh=2, refresh_late=0)
    assert m.conditioned(mu, pa, refresh=1)(fu, t).shape == (2, c.future_len, c.motion_dim)


def test_refresh_late_keeps_the_states_longer_below_half_the_noise():
    "refresh=2, late=4 on T=100: full passes at calls 0 and 2 (t > 50), then once 4 calls have passed (call 6), and at t = 0."
    torch.manual_seed(0)
    c = Config.from_preset("toy")
    m = Denoiser(c).eval()
    mu, pa, fu, _ = example_inputs(c, 1)
    full, spy = [], m.predict
    m.predict = lambda *a, **k: (full.append(int(a[2][0])), spy(*a, **k))[1]
    with torch.no_grad():
        f = m.conditioned(mu, pa, refresh=2, refresh_late=4)
        for s in (90, 80, 70, 60, 50, 40, 30, 20, 10, 0): f(fu, torch.full((1,), s))
    assert full == [90, 70, 30, 0]


def test_prefix_attention_never_lets_music_and_past_see_the_future():
    "attention='prefix': the music and past features, and the prediction's dependence on them, ignore the noised future and t."
    torch.manual_seed(0)
    c = Config.from_preset("toy", attention="prefix", aligned_music=True)
    m = Denoiser(c).eval()
    mu, pa, fu, t = inputs(c, 2)
    with torch.no_grad():
        a = m(mu, pa, fu, t, return_features=True)
        b = m(mu, pa, fu.flip(0) * 3, t.flip(0) + 1, return_features=True)
        full = Denoiser(c.replace(attention="full")).eval()
        full.load_state_dict(m.state_dict())                        # the same weights: only who reads whom differs
        fa, fb = full(mu, pa, fu, t, return_features=True), full(mu, pa, fu.flip(0) * 3, t.flip(0) + 1, return_features=True)
    assert torch.equal(a["music"], b["music"]) and torch.equal(a["past"], b["past"])
    assert (fa["past"] - fb["past"]).abs().max() > 1e-3              # with full attention they do move
    assert (a["x0"] - fa["x0"]).abs().max() > 1e-3                   # and the two networks predict differently
    changed = m(mu, pa * 0, fu, t)                                   # the future still reads the past
    assert (changed - a["x0"]).abs().max() > 1e-3


def test_prefix_attention_config_rules():
    with pytest.raises(ValueError, match="attention must be one of"): Config.from_preset("toy", attention="causal")
    with pytest.raises(ValueError, match="needs t_embed='add'"): Config.from_preset("toy", attention="prefix", t_embed="token")
    with pytest.raises(ValueError, match="must both be 1"): Config.from_preset("toy", attention="prefix", sample_refresh_late=2)
    assert Config.from_stored({k: v for k, v in Config.from_preset("toy").to_dict().items() if k != "attention"}).attention == "full"
    m = Denoiser(Config.from_preset("toy", attention="prefix", cond_drop_prob=0.1))
    mu, pa, fu, t = inputs(m.config, 2)
    with pytest.raises(ValueError, match="does exactly"): m.conditioned(mu, pa, 2.0, refresh=3)
    with pytest.raises(ValueError, match="keep is for attention='full'"): m.predict(m.condition(mu, pa), fu, t, keep=[])


def test_keys_values_alone_match_the_full_projection():
    "SelfAttention.keys_values: the keys and values of `heads`, from the plain layer's weights or from any other layer."
    torch.manual_seed(0)
    att = SelfAttention(32, 4).eval()
    x = torch.randn(2, 7, 32)
    with torch.no_grad():
        ref = att.heads(x)[1:]
        torch.testing.assert_close(att.keys_values(x), ref)
        class Opaque(torch.nn.Module):                       # like sampling.PackedLinear: no `.weight` to slice
            def __init__(self, lin): super().__init__(); self.lin = lin
            def forward(self, x): return self.lin(x)
        att.qkv = Opaque(att.qkv)
        torch.testing.assert_close(att.keys_values(x), ref)


def test_auto_picks_bf16_only_on_gpus_with_bfloat16_units(monkeypatch):
    "torch reports bfloat16 support on a V100 too, where it is emulated and slow: 'auto' must look at the compute capability."
    from longdancediff.model import fast_bf16, resolve_precision
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "is_bf16_supported", lambda *a, **k: True)
    for cap, fast in [((7, 0), False), ((7, 5), False), ((8, 0), True), ((9, 0), True)]:
        monkeypatch.setattr(torch.cuda, "get_device_capability", lambda device=None, cap=cap: cap)
        assert fast_bf16("cuda:0") is fast
        assert resolve_precision("auto", "cuda:0") == ("bf16" if fast else "fp32")


@pytest.mark.parametrize("readout", ["anchor", "anchor-delta", "skip", "anchor-skip"])
@pytest.mark.parametrize("overrides", [dict(), dict(attention="prefix"), dict(cond_drop_prob=0.1, guidance_weight=2.0),
                                       dict(sample_refresh=3)])
def test_readout_in_every_path(readout, overrides):
    "Every path (plain, prefix, guided, refreshed) reads the head the same way: the direct network's output, read out."
    c = Config.from_preset("toy", readout=readout, **overrides)
    torch.manual_seed(0)
    plain = Denoiser(c.replace(readout="direct")).eval()
    read = Denoiser(c).eval()
    read.load_state_dict(plain.state_dict())
    mu, pa, fu, t = example_inputs(c)
    w, refresh = c.guidance_weight, c.sample_refresh

    def want(f, x, tt):
        anchor = pa[:, -1:] if readout.startswith("anchor") else 0.0
        if readout == "anchor": return anchor + f
        if readout == "anchor-delta": return anchor + f.cumsum(1)
        a = plain.signal[tt][:, None, None]
        return anchor + a * (x - a * anchor) + (1 - a * a).sqrt() * f

    with torch.no_grad():
        torch.testing.assert_close(read.guided(mu, pa, fu, t, w), want(plain.guided(mu, pa, fu, t, w), fu, t), atol=1e-5, rtol=0)
        f, g = read.conditioned(mu, pa, w, refresh=refresh), plain.conditioned(mu, pa, w, refresh=refresh)
        for step in (t, t // 2, torch.zeros_like(t)):              # several calls: a refreshing denoiser keeps state
            torch.testing.assert_close(f(fu, step), want(g(fu, step), fu, step), atol=1e-5, rtol=0)
