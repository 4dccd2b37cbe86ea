"""Tests of long-term sampling (`longdancediff.sampling`): the Dance container, seeds, the chunk loop, memory."""
import os, pickle
from pathlib import Path

import numpy as np
import pytest
import torch

from longdancediff import sampling as S
from longdancediff.sampling import Dance, DanceModel, DanceSampler, generate, idle_motion, chunk_starts
from longdancediff.model import Config, Denoiser, backend_policy, float32_settings
from longdancediff.data import Normalizer


@pytest.fixture(scope="module", autouse=True)
def one_thread():
    "Tiny models run fastest on one thread, and the test machine is shared."
    n = torch.get_num_threads(); torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


def identity():
    "A normalizer that changes nothing (the tests use an untrained model: only the mechanics matter)."
    return Normalizer(np.zeros(295), np.ones(295))


@pytest.fixture(scope="module")
def toy():
    torch.manual_seed(0)
    c = Config.from_preset("toy", sample_steps=3)
    return DanceModel(Denoiser(c).eval(), identity())


def music(c, seconds, seed=0):
    return np.random.default_rng(seed).normal(size=(int(seconds * c.fps), c.music_dim)).astype(np.float32)



# ---------------------------------------------------------------- seeds and schedule

def test_idle_seed_stands_on_the_floor():
    d = idle_motion(120)
    assert abs(d.joints[:, [7, 8, 10, 11], 1].min()) < 1e-5
    assert np.abs(np.diff(d.joints, axis=0)).max() < 0.01


def test_chunk_schedule_covers_exactly_the_dance():
    for n, K, F, keep in [(100, 30, 10, False), (95, 30, 10, True), (1, 30, 10, False), (1201, 120, 20, True)]:
        s = chunk_starts(n, K, F, keep)
        covered = np.zeros(n, bool)
        for a in s: covered[a:a + F] = True
        assert covered[K if keep else 0:].all() and (not keep or not covered[:K].any())
        assert s[-1] < n <= s[-1] + F


# ---------------------------------------------------------------- generation

def test_length_is_exact_for_any_seconds(toy):
    c = toy.config
    for sec, keep in [(1.0, False), (1.05, False), (2.0, True), (0.6 + 1 / 60, True)]:
        d = generate(toy, music(c, 3), seconds=sec, keep_seed=keep)
        assert len(d) == round(sec * c.fps) and np.isfinite(d.joints).all()
    d = generate(toy, music(c, 1.5))                                # default: the whole music
    assert len(d) == 90 and d.meta["chunk"] == c.future_len and d.meta["chunk_offset"] == 0


def test_too_long_or_wrong_music_is_refused(toy):
    c = toy.config
    with pytest.raises(ValueError, match="cannot make a 5.00 s dance"): generate(toy, music(c, 2), seconds=5)
    with pytest.raises(ValueError, match=r"needs \(N, 16\)"): generate(toy, np.zeros((100, 7), np.float32))
    with pytest.raises(FileNotFoundError, match="no such music file"): generate(toy, "/no/such/music.wav")
    with pytest.raises(TypeError, match="needs a DanceModel"): generate(toy.model, music(c, 1))


def test_keep_seed_puts_the_seed_first(toy):
    c = toy.config
    seed = idle_motion(c.past_len + 15)
    d = generate(toy, music(c, 2), seed_motion=seed, keep_seed=True)
    np.testing.assert_allclose(d.poses[:c.past_len], seed.poses[-c.past_len:])
    assert d.meta["chunk_offset"] == c.past_len


def test_short_seed_is_refused(toy):
    with pytest.raises(ValueError, match="at least past_len"):
        generate(toy, music(toy.config, 1), seed_motion=idle_motion(5))


def test_seeded_and_reproducible(toy):
    c = toy.config
    m = music(c, 1)
    a, b, other = generate(toy, m, seed=3), generate(toy, m, seed=3), generate(toy, m, seed=4)
    np.testing.assert_array_equal(a.poses, b.poses)
    assert np.abs(a.poses - other.poses).max() > 1e-3


def test_batch_equals_one_by_one(toy):
    "Each dance of a batch draws its own noise: batching does not change the dances."
    c = toy.config
    ms = [music(c, 1, seed=0), music(c, 1.5, seed=1)]
    batch = generate(toy, ms, seed=[5, 6])
    assert [len(d) for d in batch] == [60, 90]
    for m, s, d in zip(ms, [5, 6], batch):
        alone = generate(toy, m, seed=s)
        np.testing.assert_allclose(d.poses, alone.poses, atol=1e-4)
        assert d.meta["seed"] == s


def test_ddpm_and_guidance(toy):
    c = toy.config
    d = generate(toy, music(c, 0.5), sampler="ddpm")
    assert len(d) == 30 and d.meta["steps"] == c.T and np.isfinite(d.poses).all()
    with pytest.raises(ValueError, match="cond_drop_prob > 0"): generate(toy, music(c, 0.5), guidance=2.0)
    with pytest.raises(ValueError, match="sampler must be one of ddim, ddpm, dpm"): generate(toy, music(c, 0.5), sampler="euler")
    cfg = DanceModel(Denoiser(Config.from_preset("toy", sample_steps=2, cond_drop_prob=0.1)).eval(), identity())
    g = generate(cfg, music(c, 0.5), guidance=2.0)
    assert np.isfinite(g.poses).all() and g.meta["guidance"] == 2.0


def test_state_does_not_grow_with_length(toy):
    "What the loop carries between chunks is the same for a 2 s and a 2 min dance; only the outputs grow."
    c = toy.config
    mk = lambda sec: DanceSampler(toy.model, toy.motion_norm, None, [music(c, sec)], [int(sec * c.fps)], [0],
                                  [idle_motion(c.past_len)])
    short, long = mk(2), mk(120)
    assert short.state_nbytes() == long.state_nbytes()
    for _ in range(3): short.step(); long.step()
    assert short.state_nbytes() == long.state_nbytes()
    assert tuple(long.past.shape) == (1, c.past_len, c.motion_dim)
    assert long.poses.nbytes == 60 * short.poses.nbytes                # the output is the only thing that scales


def test_chunks_continue_the_past(toy):
    "The past of chunk k+1 ends with chunk k exactly as the network made it."
    c = toy.config
    ds = DanceSampler(toy.model, toy.motion_norm, None, [music(c, 1)], [60], [0], [idle_motion(c.past_len)])
    ds.step(); before = ds.past.clone()
    ds.step()
    torch.testing.assert_close(ds.past[:, :-c.future_len], before[:, c.future_len:])


# ---------------------------------------------------------------- hostile input
NAN, INF = float("nan"), float("inf")


@pytest.mark.parametrize("kw,message", [
    (dict(guidance=NAN), "guidance must be a finite number"), (dict(guidance=INF), "guidance must be"),
    (dict(guidance=-1.0), "guidance must be"), (dict(eta=NAN), "eta must be a finite number in \\[0, 1\\]"),
    (dict(eta=1.5), "eta must be"), (dict(seconds=0), "seconds must be a finite number in \\(0"),
    (dict(seconds=-1.0), "seconds must be"), (dict(seconds=NAN), "seconds must be"), (dict(seconds=INF), "seconds must be"),
    (dict(seconds=[1.0, NAN]), "seconds must be"), (dict(steps=0), "steps must be an integer"),
    (dict(steps=2.5), "steps must be an integer"), (dict(steps="3"), "steps must be an integer"),
    (dict(steps=10**6), "steps must be an integer in \\[1, 100\\]"), (dict(seed=-1), "seed must be an integer"),
    (dict(seed=1.5), "seed must be"), (dict(seam_blend=99), "seam_blend must be an integer in \\[0, 10\\]"),
    (dict(sampler="euler"), "sampler must be")])
def test_generate_refuses_bad_settings_before_any_work(toy, kw, message):
    # the music is a missing file: a settings error must come first, before any music is read
    with pytest.raises(ValueError, match=message): generate(toy, "/no/such/music.wav", **kw)


def test_generate_refuses_bad_music_features(toy):
    c = toy.config
    bad = music(c, 1); bad[5, 3] = np.nan
    with pytest.raises(ValueError, match="music features: contains NaN or inf"): generate(toy, bad)
    with pytest.raises(ValueError, match=r"music features: shape \(60, 438\); this model needs \(N, 16\)"):
        generate(toy, np.zeros((60, 438), np.float32))
    with pytest.raises(ValueError, match=r"music features: shape \(960,\)"): generate(toy, np.zeros(960, np.float32))
    with pytest.raises(ValueError, match="60 frames .* needs 300 frames"): generate(toy, music(c, 1), seconds=5)
    d = generate(toy, torch.from_numpy(music(c, 0.5)).double(), seconds=0.5)     # torch, float64: fine
    assert len(d) == 30 and np.isfinite(d.joints).all()
    with pytest.raises(IsADirectoryError, match="is a directory"): generate(toy, Path("/tmp"))


def test_generate_refuses_bad_seed_motion(toy, tmp_path):
    c = toy.config
    with pytest.raises(TypeError, match="seed_motion must be None, a Dance or a dance file"): generate(toy, music(c, 1), seed_motion=3)
    idle = idle_motion(c.past_len)
    np.savez(tmp_path / "nan.npz", poses=np.where(np.arange(30)[:, None, None] == 3, np.nan, idle.poses), trans=idle.trans)
    with pytest.raises(ValueError, match="nan.npz: poses: contains NaN or inf"): generate(toy, music(c, 1), seed_motion=tmp_path / "nan.npz")
    with pytest.raises(ValueError, match="seed_motion is at 30 fps"):
        generate(toy, music(c, 1), seed_motion=Dance(idle.poses, idle.trans, fps=30))


def test_non_finite_chunk_stops_the_dance(toy, tmp_path):
    import copy
    broken = copy.deepcopy(toy.model)
    with torch.no_grad(): broken.head.bias.fill_(INF)
    with pytest.raises(FloatingPointError, match="generation produced NaN or inf at chunk 0"):
        generate(DanceModel(broken, toy.motion_norm), music(toy.config, 1))


def test_small_helpers_check_their_numbers():
    with pytest.raises(ValueError, match="future_len must be an integer"): chunk_starts(100, 30, 0)
    with pytest.raises(ValueError, match="n_frames must be an integer"): chunk_starts(2.5, 30, 10)
    with pytest.raises(ValueError, match="frames must be an integer"): idle_motion(0)
    with pytest.raises(ValueError, match="fps must be a finite number"): idle_motion(10, fps=NAN)
    with pytest.raises(ValueError, match=r"trans: expected shape \(3, 3\)"): S.joints_from_poses(np.zeros((3, 24, 3)), np.zeros((2, 3)))
    j = S.joints_from_poses(torch.zeros(3, 24, 3, dtype=torch.float64), torch.zeros(3, 3))
    assert j.shape == (3, 24, 3) and j.dtype == np.float32


# ---------------------------------------------------------------- the first window (lead_in)

@pytest.mark.parametrize("preset", ["paper", "demo", "toy"])
def test_first_window_padding_with_mirror_is_at_most_trainings(preset):
    c = Config.from_preset(preset)
    n = 20 * c.music_len
    train_max = S.training_padding(c)
    assert train_max == c.music_len - c.past_len - c.future_len          # "end" alignment, earliest training window
    assert S.window_padding(0, c, n) == c.music_len - c.future_len > train_max   # the old start
    for s in chunk_starts(4 * c.music_len, c.past_len, c.future_len):
        assert S.window_padding(int(s), c, n, "mirror") <= train_max
    assert S.window_padding(0, c, n, "mirror") == train_max


def test_chunk_music_mirror_counts_match_window_padding():
    c = Config.from_preset("toy")
    f = np.arange(1, 201, dtype=np.float32)[:, None].repeat(c.music_dim, 1)      # no zero inside the song
    for s in range(0, 100, c.future_len):
        for lead in S.LEAD_INS:
            w = S.chunk_music(f, s, c, lead)
            assert int((w[:, 0] == 0).sum()) == S.window_padding(s, c, len(f), lead)
    w = S.chunk_music(f, 0, c, "mirror")
    k = c.past_len
    np.testing.assert_array_equal(w[c.music_len - c.future_len - k:c.music_len - c.future_len, 0], np.arange(k, 0, -1))
    short = f[:12]                                                                  # a song shorter than the seed
    want = c.music_len - 12 - c.future_len                                           # 12 mirrored, the first future_len of the song
    assert S.window_padding(0, c, len(short), "mirror") == want
    assert int((S.chunk_music(short, 0, c, "mirror")[:, 0] == 0).sum()) == want


def test_generate_lead_in_changes_only_the_opening(toy):
    c = toy.config
    m = music(c, 3)
    old, new = generate(toy, m, seed=1), generate(toy, m, seed=1, lead_in="mirror")
    assert old.meta["lead_in"] == "silence" and new.meta["lead_in"] == "mirror" and len(old) == len(new) == len(m)
    assert np.abs(old.poses[:c.future_len] - new.poses[:c.future_len]).max() > 1e-4
    ds = DanceSampler(toy.model, toy.motion_norm, None, [m], [len(m)], [1], [idle_motion(c.past_len)], lead_in="mirror")
    pads = [S.window_padding(int(s), c, len(m), "mirror") for s in ds.starts]
    assert max(pads) <= S.training_padding(c)
    kept = [generate(toy, m, seed=1, keep_seed=True, lead_in=lead) for lead in S.LEAD_INS]   # seed on the song: no effect
    np.testing.assert_array_equal(kept[0].poses, kept[1].poses)


def test_lead_in_is_checked_before_any_work(toy):
    with pytest.raises(ValueError, match="lead_in must be one of silence, mirror"):
        generate(toy, music(toy.config, 1), lead_in="reverse")


# ---------------------------------------------------------------- speed levers: exact reuse, bf16

def guided_toy(**kw):
    torch.manual_seed(1)
    c = Config.from_preset("toy", sample_steps=4, cond_drop_prob=0.1, **kw)
    return DanceModel(Denoiser(c).eval(), identity())


@pytest.mark.parametrize("kw", [dict(), dict(aligned_music=True), dict(t_embed="token", G=False), dict(attention="prefix"),
                                dict(attention="prefix", aligned_music=True)])
@pytest.mark.parametrize("guidance", [1.0, 2.5])
def test_reuse_gives_the_plain_path_in_fp32(kw, guidance):
    dm = guided_toy(**kw)
    c = dm.config
    m = music(c, 1.5, seed=3)
    run = lambda reuse: DanceSampler(dm.model, dm.motion_norm, None, [m, m], [len(m)] * 2, [0, 1], [idle_motion(c.past_len)] * 2,
                                     guidance=guidance, reuse=reuse).run()
    for a, b in zip(run(True), run(False)):
        assert np.abs(a.joints - b.joints).max() <= 1e-6 and np.abs(a.poses - b.poses).max() <= 1e-6


def test_denoise_chunk_reuse_with_given_parts_is_exact():
    dm = guided_toy()
    c = dm.config
    sched = S.NoiseSchedule(c.T, c.schedule)
    mu, pa = torch.randn(2, c.music_len, c.music_dim), torch.randn(2, c.past_len, c.motion_dim)
    target, w = torch.randn(2, c.future_len, c.motion_dim), torch.rand(2, c.future_len, c.motion_dim).round()
    out = []
    for reuse in (True, False):
        gens, kg = [torch.Generator().manual_seed(s) for s in (0, 1)], [torch.Generator().manual_seed(9)]
        known = (target, w, lambda shape: S._noise(kg * 2, shape[1:], "cpu"))
        out.append(S.denoise_chunk(dm.model, mu, pa, gens, sched, steps=4, guidance=2.0, known=known, reuse=reuse))
    assert (out[0] - out[1]).abs().max() <= 1e-6


@pytest.mark.parametrize("reuse", [True, False])
@pytest.mark.parametrize("guidance", [1.0, 2.5])
def test_guidance_is_one_batched_forward_a_step(monkeypatch, reuse, guidance):
    "Each diffusion step runs the network once, on a batch of 2B with guidance (B without), never twice."
    dm = guided_toy()
    c, m = dm.config, dm.model
    calls = []
    predict = type(m).predict
    def counting(self, cond, noisy_future, t, **kw):
        calls.append(len(noisy_future)); return predict(self, cond, noisy_future, t, **kw)
    monkeypatch.setattr(type(m), "predict", counting)
    B, steps = 3, 4
    g = torch.Generator().manual_seed(0)
    mu, pa = torch.randn(B, c.music_len, c.music_dim, generator=g), torch.randn(B, c.past_len, c.motion_dim, generator=g)
    S.denoise_chunk(m, mu, pa, [torch.Generator().manual_seed(i) for i in range(B)], S.NoiseSchedule(c.T, c.schedule),
                    steps=steps, guidance=guidance, reuse=reuse)
    assert calls == [B * (2 if guidance != 1.0 else 1)] * steps


def test_bf16_runs_and_stays_close_to_fp32(toy):
    c = toy.config
    m = music(c, 1.0)
    a, b = generate(toy, m, seed=0), generate(toy, m, seed=0, precision="bf16")
    assert b.meta["precision"] == "bf16" and a.meta["precision"] == "fp32"
    assert np.isfinite(b.joints).all() and b.joints.dtype == np.float32
    assert np.abs(a.joints - b.joints).max() > 0                # it does change the arithmetic
    g = torch.Generator().manual_seed(0)
    mu, pa = torch.randn(1, c.music_len, c.music_dim, generator=g), torch.randn(1, c.past_len, c.motion_dim, generator=g)
    chunk = lambda p: S.denoise_chunk(toy.model, mu, pa, [torch.Generator().manual_seed(0)], S.NoiseSchedule(c.T, c.schedule),
                                      steps=2, precision=p)
    x32, x16 = chunk("fp32"), chunk("bf16")
    assert x16.dtype == torch.float32
    assert 0 < (x16 - x32).norm() / x32.norm() < 0.02           # one chunk: within 2 % (bfloat16 keeps 8 bits of mantissa)


@pytest.mark.parametrize("bad", ["fp16", "FP32", 32])
def test_precision_is_checked_before_any_work(toy, bad):
    with pytest.raises(ValueError, match="precision must be one of fp32, bf16, auto"): generate(toy, "/no/such/music.wav", precision=bad)
    with pytest.raises(ValueError, match="precision must be one of"):
        DanceSampler(toy.model, toy.motion_norm, None, [music(toy.config, 1)], [60], [0], [idle_motion(30)], precision=bad)


def test_precision_defaults_to_the_config_and_auto_follows_the_hardware(toy):
    from longdancediff.model import resolve_precision, fast_bf16
    m = music(toy.config, 0.5)
    assert generate(toy, m, seed=0).meta["precision"] == toy.config.sample_precision == "fp32"
    net = Denoiser(toy.config.replace(sample_precision="auto")).eval()
    net.load_state_dict(toy.model.state_dict())
    d = generate(DanceModel(net, toy.motion_norm, toy.music_norm), m, seed=0)
    assert d.meta["precision"] == resolve_precision("auto", "cpu") == ("bf16" if fast_bf16("cpu") else "fp32")


def test_bf16_runs_every_step_under_autocast_with_a_float32_head(toy):
    "Every step's network pass runs under bfloat16 autocast; the head, whose last prediction is the chunk, in float32."
    from longdancediff.diffusion import ddim_timesteps
    c = toy.config
    seen = []
    class Spy(torch.nn.Module):
        def __init__(self, m): super().__init__(); self.m, self.config = m, m.config
        def conditioned(self, *a, **k):
            f = self.m.conditioned(*a, **k)
            def g(x, t):
                out = f(x, t)
                seen.append((int(t[0]), torch.is_autocast_enabled("cpu"), out.dtype)); return out
            return g
    g = torch.Generator().manual_seed(0)
    mu, pa = torch.randn(1, c.music_len, c.music_dim, generator=g), torch.randn(1, c.past_len, c.motion_dim, generator=g)
    for sampler in ("ddim", "dpm++"):
        for precision, amp in (("bf16", True), ("fp32", False)):
            seen.clear()
            x = S.denoise_chunk(Spy(S.bf16_weights(toy.model) if amp else toy.model), mu, pa, [torch.Generator().manual_seed(0)],
                                S.NoiseSchedule(c.T, c.schedule), sampler=sampler, steps=4, precision=precision)
            assert [t for t, _, _ in seen] == ddim_timesteps(c.T, 4).tolist() and seen[-1][0] == 0
            assert [(a, d) for _, a, d in seen] == [(amp, torch.float32)] * 4, seen
            assert x.dtype == torch.float32


def test_the_head_rounds_nothing_under_bf16():
    "Under autocast the body rounds to bfloat16, the head does not: its output equals the float32 head applied to the body's features."
    torch.manual_seed(0)
    c = Config.from_preset("toy")
    m = Denoiser(c).eval()
    fast = S.bf16_weights(m)
    assert fast.head.weight.dtype == torch.float32 and fast.blocks[0].ff[0] is not m.blocks[0].ff[0]
    mu, pa, fu = torch.randn(2, c.music_len, c.music_dim), torch.randn(2, c.past_len, c.motion_dim), torch.randn(2, c.future_len, c.motion_dim)
    t = torch.tensor([0, 40])
    with torch.no_grad(), S.precision_context("cpu", "bf16"):
        feats = fast(mu, pa, fu, t, return_features=True)
        x0 = feats["x0"]
    assert x0.dtype == torch.float32
    with torch.no_grad():
        ref = torch.nn.functional.linear(feats["future"].float(), m.head.weight, m.head.bias)    # the normed features
    torch.testing.assert_close(x0, ref, rtol=1e-6, atol=1e-6)
    on_grid = x0.to(torch.bfloat16).float()
    assert (x0 != on_grid).float().mean() > 0.5                # most numbers are not on bfloat16's grid


def test_dpm_solver_makes_dances_and_refuses_noise(toy):
    m = music(toy.config, 0.5)
    d = generate(toy, m, seed=0, sampler="dpm++", steps=3)
    assert d.meta["sampler"] == "dpm++" and d.meta["steps"] == 3 and np.isfinite(d.joints).all()
    assert np.array_equal(d.joints, generate(toy, m, seed=0, sampler="dpm++", steps=3).joints)     # deterministic
    assert not np.array_equal(d.joints, generate(toy, m, seed=0, sampler="ddim", steps=3).joints)
    with pytest.raises(ValueError, match="dpm\\+\\+ sampler is deterministic"): generate(toy, m, sampler="dpm++", eta=0.5)
    with pytest.raises(ValueError, match="sampler must be one of ddim, ddpm, dpm\\+\\+"): generate(toy, m, sampler="euler")


def test_bf16_weights_compute_what_autocast_computes():
    dm = guided_toy(aligned_music=True)
    m = dm.model
    fast = S.bf16_weights(m, pack=False)
    assert fast.head.weight.dtype == torch.float32 and fast.norm.weight.dtype == torch.float32                # the head stays float32
    assert isinstance(fast.blocks[0].attn.out, S.PackedLinear) or fast.blocks[0].attn.out.weight.dtype == torch.bfloat16
    c = dm.config
    mu, pa, fu = torch.randn(2, c.music_len, c.music_dim), torch.randn(2, c.past_len, c.motion_dim), torch.randn(2, c.future_len, c.motion_dim)
    t = torch.tensor([3, 70])
    with torch.no_grad(), S.precision_context("cpu", "bf16"):
        assert torch.equal(fast.conditioned(mu, pa, 2.0)(fu, t), m.conditioned(mu, pa, 2.0)(fu, t))
    with pytest.raises(ValueError, match="precision must be one of"): S.precision_context("cpu", "half")


# ---------------------------------------------------------------- refresh and packed bfloat16 weights
def test_refresh_one_is_the_exact_sampler_and_more_keeps_states(toy):
    m = music(toy.config, 1.0)
    base = generate(toy, m, seed=0, steps=6)
    assert base.meta["refresh"] == [toy.config.sample_refresh, toy.config.sample_refresh_late] == [1, 1]
    assert np.array_equal(generate(toy, m, seed=0, steps=6, refresh=1).joints, base.joints)
    r3 = generate(toy, m, seed=0, steps=6, refresh=3)
    assert r3.meta["refresh"] == [3, 3] and np.isfinite(r3.joints).all()
    assert generate(toy, m, seed=0, steps=6, refresh=(2, 4)).meta["refresh"] == [2, 4]
    assert 0 < np.abs(r3.joints - base.joints).max()                # an approximation: the dance moves a little


def test_refresh_counts_full_passes_per_chunk(toy):
    c = toy.config
    net = toy.model
    full, spy = [], net.predict
    net.predict = lambda *a, **k: (full.append(1), spy(*a, **k))[1]
    try:
        g = torch.Generator().manual_seed(0)
        mu, pa = torch.randn(1, c.music_len, c.music_dim, generator=g), torch.randn(1, c.past_len, c.motion_dim, generator=g)
        for refresh, n in ((1, 10), (2, 5 + 1), (4, 3 + 1), ((2, 4), 5)):   # t = 99, 88, ..., 11, 0: calls 0, k, 2k, ... and t = 0
            full.clear()
            S.denoise_chunk(net, mu, pa, [torch.Generator().manual_seed(0)], S.NoiseSchedule(c.T, c.schedule), steps=10,
                            refresh=refresh)
            assert len(full) == n, (refresh, len(full))
    finally: del net.predict


def test_refresh_is_checked_before_any_work(toy):
    with pytest.raises(ValueError, match="refresh must be an integer in"): generate(toy, "/no/such/music.wav", refresh=0)
    with pytest.raises(ValueError, match="refresh must be an integer in"): generate(toy, "/no/such/music.wav", refresh=(2, 0))
    with pytest.raises(ValueError, match="an integer or a pair"): generate(toy, "/no/such/music.wav", refresh=(2, 3, 4))
    with pytest.raises(ValueError, match="needs reuse=True"):
        DanceSampler(toy.model, toy.motion_norm, None, [music(toy.config, 1)], [60], [0], [idle_motion(30)], refresh=2, reuse=False)
    tok = DanceModel(Denoiser(toy.config.replace(t_embed="token")).eval(), identity())
    with pytest.raises(ValueError, match="t_embed='add'"): generate(tok, music(toy.config, 1), refresh=2)
    pre = DanceModel(Denoiser(toy.config.replace(attention="prefix")).eval(), identity())
    with pytest.raises(ValueError, match="attention='prefix'"): generate(pre, "/no/such/music.wav", refresh=2)


def test_prefix_model_samples_in_bf16_close_to_fp32(toy):
    "A prefix model through bf16 autocast, and through bf16 weights packed for oneDNN where this torch packs: near fp32."
    torch.manual_seed(0)
    dm = DanceModel(Denoiser(toy.config.replace(attention="prefix")).eval(), identity())
    m = music(dm.config, 1.0, seed=2)
    runs = {p: generate(dm, m, seed=4, precision=p) for p in ("fp32", "bf16")}
    a, b = runs["fp32"].joints, runs["bf16"].joints
    assert np.isfinite(b).all() and np.abs(a - b).max() < 0.05 * np.abs(a).max()
    mu, pa = torch.randn(2, dm.config.music_len, dm.config.music_dim), torch.randn(2, dm.config.past_len, dm.config.motion_dim)
    fu, t = torch.randn(2, dm.config.future_len, dm.config.motion_dim), torch.tensor([5, 50])
    with torch.no_grad():
        ref = dm.model.conditioned(mu, pa)(fu, t)
        for pack in ([False, True] if S.can_pack("cpu") else [False]):
            fast = S.bf16_weights(dm.model, pack=pack)
            with S.precision_context("cpu", "bf16"): out = fast.conditioned(mu, pa)(fu, t)
            assert (out.float() - ref).abs().max() < 0.05 * ref.abs().max(), pack


needs_packing = pytest.mark.skipif(not S.can_pack("cpu"), reason="this torch has no oneDNN linear packing")


@needs_packing
def test_packed_linear_is_the_bf16_linear_and_fuses_gelu_within_one_rounding():
    torch.manual_seed(0)
    lin, x = torch.nn.Linear(64, 96), torch.randn(2, 7, 64)
    with torch.no_grad():
        plain = torch.nn.functional.linear(x.bfloat16(), lin.weight.bfloat16(), lin.bias.bfloat16())
        assert torch.equal(S.PackedLinear(lin)(x), plain)                       # bit for bit
        fused = S.PackedLinear(lin, gelu=True)(x).float()
        ref = torch.nn.functional.gelu(plain.float())
        assert fused.dtype == torch.float32 and (fused - ref).abs().max() <= 2 * 2 ** -8 * ref.abs().max()
        assert not torch.equal(fused, ref)                                        # the GELU does run inside


@needs_packing
@pytest.mark.parametrize("k,mode", [(1, "zeros"), (3, "zeros"), (3, "replicate"), (5, "replicate")])
def test_packed_conv_is_the_convolution_to_bf16_rounding(k, mode):
    torch.manual_seed(0)
    conv, x = torch.nn.Conv1d(30, 48, k, padding=k // 2, padding_mode=mode), torch.randn(2, 30, 20)
    with torch.no_grad():
        ref, out = conv(x), S.PackedConv1d(conv)(x).float()
    assert out.shape == ref.shape and (out - ref).abs().max() < 1e-2 * ref.abs().max()
    wrong = x.clone(); wrong[..., 0] += 10                                       # the first frame reaches its neighbours only
    with torch.no_grad(): moved = (S.PackedConv1d(conv)(wrong).float() - out).abs().amax((0, 1))
    assert (moved[:k // 2 + 1] > 0.1).all() and (moved[k // 2 + 1:] < 0.05).all()


def test_packed_conv_refuses_what_it_cannot_pack():
    with pytest.raises(ValueError, match="length-keeping"): S.PackedConv1d(torch.nn.Conv1d(4, 4, 3, stride=2, padding=1))
    with pytest.raises(ValueError, match="length-keeping"): S.PackedConv1d(torch.nn.Conv1d(4, 4, 2))


@needs_packing
def test_packed_weights_stay_within_bf16_rounding_of_plain_bf16():
    dm = guided_toy(aligned_music=True)
    m, c = dm.model, dm.config
    plain, packed = S.bf16_weights(m, pack=False), S.bf16_weights(m)
    n_lin, n_conv = (sum(type(x) is kind for x in m.modules()) for kind in (torch.nn.Linear, torch.nn.Conv1d))
    assert sum(isinstance(x, S.PackedConv1d) for x in packed.modules()) == n_conv > 0
    assert sum(isinstance(x, S.PackedLinear) for x in packed.modules()) == n_lin + n_conv > n_conv    # a conv holds one
    assert sum(isinstance(x, S.PackedLinear) and x.gelu for x in packed.modules()) == c.n_layers    # each block's GELU fused
    assert not any(isinstance(x, (S.PackedLinear, S.PackedConv1d)) for x in plain.modules())
    assert type(packed.head) is type(m.head)                        # the head slices its input first: kept as it is
    mu, pa, fu = torch.randn(2, c.music_len, c.music_dim), torch.randn(2, c.past_len, c.motion_dim), torch.randn(2, c.future_len, c.motion_dim)
    t = torch.tensor([3, 70])
    with torch.no_grad(), S.precision_context("cpu", "bf16"):
        a, b = packed.conditioned(mu, pa, 2.0)(fu, t), plain.conditioned(mu, pa, 2.0)(fu, t)
        f, g = packed.conditioned(mu, pa, 2.0, refresh=2), plain.conditioned(mu, pa, 2.0, refresh=2)
        pairs = [(f(fu, torch.full((2,), s)), g(fu, torch.full((2,), s))) for s in (90, 60, 30)]
    for x, y in [(a, b), *pairs]:
        assert 0 < (x - y).norm() / y.norm() < 0.02


def test_can_pack_is_false_off_the_cpu():
    assert S.can_pack("meta") is False


def test_every_chunk_is_made_under_the_backend_policy(toy, monkeypatch):
    "Float32 sampling is float32 on a GPU too: no TF32 convolutions or products while a chunk is denoised, the settings back after."
    seen = []
    denoise = S.denoise_chunk
    def recording(*a, **kw):
        seen.append(tuple(float32_settings().items()))
        return denoise(*a, **kw)
    monkeypatch.setattr(S, "denoise_chunk", recording)
    monkeypatch.setattr(torch.backends.cudnn, "allow_tf32", True)       # PyTorch's default
    monkeypatch.setattr(torch.backends.cudnn, "benchmark", True)
    outside = float32_settings()
    with backend_policy(): policy = float32_settings()
    c = toy.config
    generate(toy, music(c, 2 * c.future_len / c.fps), seed=0)
    assert len(seen) == 2 and set(seen) == {tuple(policy.items())} and policy != outside
    assert float32_settings() == outside and torch.backends.cudnn.allow_tf32 and torch.backends.cudnn.benchmark
