"""The MI term (07_mi) in its three forms: known answers, bounds, gradient directions, batch checks, the one constructor
that training and checkpoint checking share, and the full-attention demo checkpoint (code form) sampling as before."""
import math, os
from pathlib import Path
from types import SimpleNamespace

import pytest
import torch

from longdancediff.mi import (MILoss, VSDLoss, KLLoss, SharedHead, CodeHead, code_mutual_information, code_table,
                              js_divergence, kl_divergence, mi_term)
from longdancediff.model import Config

torch.set_num_threads(1)
LOG2, K = math.log(2), 8


def confident(mi: MILoss, scale: float = 50.0) -> MILoss:
    "Scale the heads' last layers so that their codes are nearly one-hot (random heads are near-uniform)."
    with torch.no_grad():
        for h in (mi.past_head, mi.future_head): h.mlp[2].weight.mul_(scale)
    return mi


def twin_heads(L=5, D=7, seed=0) -> MILoss:
    "A code-form term whose future head is a copy of its past head (same window length), confident."
    torch.manual_seed(seed)
    mi = MILoss(L, L, D, n_codes=K)
    mi.future_head.load_state_dict(mi.past_head.state_dict())
    return confident(mi)


# ---- code form
def test_code_table_and_code_mi_known_answers():
    onehot = torch.nn.functional.one_hot(torch.arange(64) % K, K).float()
    P = code_table(onehot, onehot)
    assert P.sum().item() == pytest.approx(1.0) and torch.allclose(P, torch.eye(K) / K)
    assert code_mutual_information(onehot, onehot).item() == pytest.approx(math.log(K), rel=1e-5)
    assert code_mutual_information(onehot, torch.full((64, K), 1 / K)).item() == pytest.approx(0.0, abs=1e-6)
    with pytest.raises(ValueError, match="must both be"): code_table(onehot, onehot[:, :4])


def test_code_form_is_about_zero_for_independent_inputs_and_large_for_identical_ones():
    mi, g = twin_heads(), torch.Generator().manual_seed(1)
    with torch.no_grad():
        indep = torch.stack([mi(torch.randn(16, 5, 7, generator=g), torch.randn(16, 5, 7, generator=g), adversarial=False)
                             for _ in range(200)])
        plain = torch.stack([code_mutual_information(*mi.codes(torch.randn(16, 5, 7, generator=g), torch.randn(16, 5, 7, generator=g)))
                             for _ in range(200)])
        x = torch.randn(64, 5, 7, generator=g)
        same = mi(x, x, adversarial=False).item()
    assert abs(indep.mean().item()) < 0.03 < plain.mean().item()      # debiased ~0; the plain estimate is biased up
    assert same > 10 * abs(indep.mean().item()) and same > 0.3         # identical inputs: far above independent ones


def test_code_form_is_bounded_with_finite_gradient_for_huge_inputs():
    torch.manual_seed(0)
    mi = MILoss(6, 3, 295, n_codes=K)
    fut = (-1e6 * torch.randn(16, 3, 295)).requires_grad_()
    v = mi(1e6 * torch.randn(16, 6, 295), fut)
    v.backward()
    assert torch.isfinite(v) and -math.log(K) - 1e-5 <= v.item() <= math.log(K) + 1e-5
    assert torch.isfinite(fut.grad).all() and all(torch.isfinite(p.grad).all() for p in mi.parameters())


def test_code_form_gradients_denoiser_descends_heads_ascend():
    mi, g = twin_heads(), torch.Generator().manual_seed(2)
    past = torch.randn(64, 5, 7, generator=g)
    grads, fut0 = {}, past + 0.1 * torch.randn(64, 5, 7, generator=g)
    for adv in (True, False):
        mi.zero_grad(); fut = fut0.clone().requires_grad_()
        mi(past, fut, adversarial=adv).backward()
        grads[adv] = fut.grad.clone(), [p.grad.clone() for p in mi.parameters()]
    fut = fut0.clone().requires_grad_()
    # the future (the denoiser's output) gets the plain gradient of the MI: a descent step lowers it
    mi.zero_grad(); v0 = mi(past, fut); v0.backward()
    with torch.no_grad(): v1 = mi(past, fut - 0.5 * fut.grad / fut.grad.norm() * math.sqrt(fut.numel()) * 1e-2)
    assert v1.item() < v0.item()
    # two reversals cancel on the future; one reversal negates the heads' gradients
    f_adv, h_adv = grads[True]; f_plain, h_plain = grads[False]
    assert f_adv.abs().sum() > 0 and torch.allclose(f_adv, f_plain, atol=1e-7)
    assert all(torch.allclose(a, -b, atol=1e-7) for a, b in zip(h_adv, h_plain))


def test_detached_mismatched_pairs_same_value_gradient_from_matched_term_only():
    torch.manual_seed(3)
    a, b = MILoss(4, 4, 6), MILoss(4, 4, 6, detach_mismatched=True)
    b.load_state_dict(a.state_dict()); confident(a); confident(b)
    past, fut0 = torch.randn(16, 4, 6), torch.randn(16, 4, 6)
    f1, f2, f3 = (fut0.clone().requires_grad_() for _ in range(3))
    va, vb = a(past, f1), b(past, f2)
    assert va.item() == pytest.approx(vb.item(), abs=1e-6)
    va.backward(); vb.backward()
    p, q = b.codes(past, f3)
    code_mutual_information(p, q).backward()                           # the matched term alone, plain gradient
    assert torch.allclose(f2.grad, f3.grad, atol=1e-7) and not torch.allclose(f1.grad, f2.grad, atol=1e-7)


def test_code_form_batch_checks():
    mi = MILoss(6, 3, 10)
    with pytest.raises(ValueError, match="at least 2"): mi(torch.randn(1, 6, 10), torch.randn(1, 3, 10))
    with pytest.raises(ValueError, match="4 pasts but 3 futures"): mi(torch.randn(4, 6, 10), torch.randn(3, 3, 10))
    with pytest.raises(ValueError, match=r"expected a window \(B, 3, 10\)"): mi(torch.randn(4, 6, 10), torch.randn(4, 5, 10))


# ---- vsd form
def test_js_divergence_known_answers_and_bounds():
    a = torch.randn(32, K)
    assert torch.allclose(js_divergence(a, a), torch.zeros(32), atol=1e-6)            # identical predictions: 0
    hot = 1e30 * torch.eye(K)
    assert torch.allclose(js_divergence(hot, hot.roll(1, 1)), torch.full((K,), LOG2))   # disjoint one-hots: log 2
    for s in (1.0, 1e3, 1e30):
        x, y = (s * torch.randn(64, K)).requires_grad_(), (s * torch.randn(64, K)).requires_grad_()
        d = js_divergence(x, y); d.sum().backward()
        assert torch.isfinite(d).all() and (d >= 0).all() and (d <= LOG2 + 1e-6).all()
        assert torch.isfinite(x.grad).all() and torch.isfinite(y.grad).all()
    with pytest.raises(ValueError, match="must both be"): js_divergence(a, a[:, :3])


def test_vsd_form_identical_inputs_give_zero_and_any_length_window_works():
    torch.manual_seed(0)
    term = VSDLoss(11, n_codes=K)
    x = torch.randn(4, 9, 11)
    assert term(x, x).item() == pytest.approx(0.0, abs=1e-6)               # d_p = d_f: no divergence, the loss's maximum
    v = term(torch.randn(4, 30, 11), torch.randn(4, 10, 11))                # past and future of different lengths
    assert -LOG2 - 1e-6 <= v.item() <= 0.0
    dp, df = term.predictions(torch.randn(4, 30, 11), torch.randn(4, 1, 11))
    assert dp.shape == df.shape == (4, K) and torch.allclose(dp.sum(-1), torch.ones(4))


def test_vsd_form_finite_for_huge_inputs_and_the_denoiser_is_pushed_apart():
    torch.manual_seed(1)
    term = VSDLoss(11)
    fut = (1e6 * torch.randn(8, 5, 11)).requires_grad_()
    v = term(-1e6 * torch.randn(8, 20, 11), fut); v.backward()
    assert torch.isfinite(v) and torch.isfinite(fut.grad).all()
    assert not any(p.requires_grad for p in term.parameters())               # the head is frozen
    past = torch.randn(64, 20, 11)
    fut = (past[:, -5:] + 0.1 * torch.randn(64, 5, 11)).requires_grad_()
    v0 = term(past, fut); v0.backward()
    with torch.no_grad(): v1 = term(past, fut - 0.05 * fut.grad / fut.grad.abs().max())
    assert v1.item() < v0.item()                                             # the future's prediction moves away from the past's


def test_vsd_form_batch_checks():
    term = VSDLoss(10)
    with pytest.raises(ValueError, match="4 pasts but 3 futures"): term(torch.randn(4, 6, 10), torch.randn(3, 3, 10))
    with pytest.raises(ValueError, match=r"expected a window \(B, L >= 1, 10\)"): term(torch.randn(4, 6, 10), torch.randn(4, 3, 9))
    with pytest.raises(ValueError, match="at least 1"): term(torch.randn(0, 6, 10), torch.randn(0, 3, 10))
    with pytest.raises(ValueError, match="L >= 1"): SharedHead(10)(torch.randn(2, 0, 10))


# ---- the kl form: eq. 6 as printed through a trained genre head
def two_point(p: torch.Tensor) -> torch.Tensor:
    "Logits (log-probabilities) of the two-point distributions (p, 1 - p), `p` `(B,)`."
    return torch.stack([p, 1 - p], -1).log()


def test_kl_divergence_known_answers():
    a = torch.randn(32, 10, generator=torch.Generator().manual_seed(0))
    assert torch.allclose(kl_divergence(a, a), torch.zeros(32), atol=1e-6)                       # identical: 0
    assert torch.allclose(kl_divergence(a, a + 3.0), torch.zeros(32), atol=1e-6)                 # logits up to a shift
    u, v = torch.tensor([0.9, 0.2, 0.5, 0.01]), torch.tensor([0.3, 0.6, 0.5, 0.99])
    closed = u * (u / v).log() + (1 - u) * ((1 - u) / (1 - v)).log()
    assert torch.allclose(kl_divergence(two_point(u), two_point(v)), closed, atol=1e-5)
    assert abs(kl_divergence(two_point(u), two_point(v))[0] - kl_divergence(two_point(v), two_point(u))[0]) > 0.1   # not symmetric
    # a confident prediction against the uniform one: log K
    hot = torch.full((1, 10), -1e4); hot[0, 3] = 0.0
    assert kl_divergence(hot, torch.zeros(1, 10)).item() == pytest.approx(math.log(10), abs=1e-5)
    assert (kl_divergence(two_point(u), two_point(v), cap=0.5) <= 0.5).all()
    assert kl_divergence(two_point(u), two_point(v), cap=0.5)[3].item() == 0.5                   # 4.5 nats, capped
    with pytest.raises(ValueError, match="must both be"): kl_divergence(a, a[:, :4])
    with pytest.raises(ValueError, match="cap must be positive"): kl_divergence(a, a, cap=-1.0)


@pytest.mark.parametrize("scale", [1e3, 1e10, 1e30])
def test_kl_divergence_value_and_gradient_finite_for_extreme_logits(scale):
    g = torch.Generator().manual_seed(1)
    x, y = (scale * torch.randn(64, 10, generator=g)).requires_grad_(), (scale * torch.randn(64, 10, generator=g)).requires_grad_()
    d = kl_divergence(x, y)                                                                      # uncapped: at most the floor
    (d.sum() + kl_divergence(x, y, cap=math.log(10)).sum()).backward()
    assert torch.isfinite(d).all() and (d >= 0).all() and (d <= 80.0 + 1e-3).all()
    assert torch.isfinite(x.grad).all() and torch.isfinite(y.grad).all()
    hot = scale * torch.eye(10)
    assert torch.allclose(kl_divergence(hot, hot.roll(1, 1)), torch.full((10,), 80.0), atol=1e-3)   # disjoint one-hots


def test_kl_form_term_is_bounded_and_finite_for_huge_inputs():
    torch.manual_seed(0)
    kl = KLLoss(7)
    assert kl.cap == pytest.approx(math.log(10)) and kl.n_classes == 10
    past, fut = torch.randn(16, 12, 7), torch.randn(16, 4, 7)
    assert kl(past, past).item() == pytest.approx(0.0, abs=1e-6)                                # the same window: 0
    big = (1e8 * torch.randn(16, 4, 7)).requires_grad_()
    v = kl(-1e8 * past, big); v.backward()
    assert torch.isfinite(v) and -math.log(10) - 1e-6 <= v.item() <= 0 and torch.isfinite(big.grad).all()
    with pytest.raises(ValueError, match="16 pasts but 3 futures"): kl(past, fut[:3])
    with pytest.raises(ValueError, match="cap must be positive"): KLLoss(7, cap=0.0)


def test_kl_form_term_reaches_the_future_only_and_the_cross_entropy_the_head_only():
    torch.manual_seed(0)
    kl = KLLoss(7)
    past, fut = torch.randn(16, 12, 7).requires_grad_(), torch.randn(16, 4, 7).requires_grad_()
    kl(past, fut).backward()
    assert all(p.grad is None for p in kl.parameters()) and past.grad is None
    assert fut.grad.abs().sum() > 0
    p2, f2 = past.detach().clone().requires_grad_(), fut.detach().clone().requires_grad_()
    kl.head_loss(p2, f2, torch.randint(0, 10, (16,))).backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in kl.parameters())
    with pytest.raises(ValueError, match=r"class indices in \[0, 10\)"): kl.head_loss(past, fut, torch.full((16,), -1))
    with pytest.raises(ValueError, match="class indices"): kl.head_loss(past, fut, torch.zeros(16))
    with pytest.raises(ValueError, match="genre"): kl.head_loss(past, fut, torch.zeros(15, dtype=torch.long))


def test_kl_form_in_the_objective_head_from_cross_entropy_only_denoiser_from_kl_only():
    "The head's gradient in the total loss is the cross-entropy's; the denoiser's is what recon, mp and the KL give."
    from longdancediff.train import TrainObjective
    c = Config.from_preset("toy", I=True, mi_form="kl", d_model=32, n_layers=1, ff_dim=64, dropout=0.0, lambda_mi=1.0)
    torch.manual_seed(0)
    obj = TrainObjective(c)
    B, g = 6, torch.Generator().manual_seed(0)
    args = (torch.randn(B, c.music_len, c.music_dim, generator=g), torch.randn(B, c.past_len, c.motion_dim, generator=g),
            torch.randn(B, c.future_len, c.motion_dim, generator=g), torch.randint(0, c.T, (B,), generator=g),
            torch.randn(B, c.future_len, c.motion_dim, generator=g))
    genre = torch.randint(0, 10, (B,), generator=g)
    def grads(pick):
        obj.zero_grad(set_to_none=True)
        terms = obj(*args, genre=genre); pick(terms).backward()
        return terms, {n: (p.grad.clone() if p.grad is not None else torch.zeros_like(p)) for n, p in obj.named_parameters()}
    terms, full = grads(lambda t: t["loss"])
    _, ce = grads(lambda t: t["mi_ce"])
    _, rest = grads(lambda t: t["recon"] + c.lambda_mp * t["mp"] + c.lambda_mi * t["mi"])
    assert terms["loss"].item() == pytest.approx((terms["recon"] + c.lambda_mp * terms["mp"] + c.lambda_mi * terms["mi"]).item(), rel=1e-6)
    head = [n for n in full if n.startswith("mi.")]
    model = [n for n in full if n.startswith("model.")]
    assert head and all(torch.allclose(full[n], ce[n], atol=1e-7) for n in head)             # head: cross-entropy only
    assert all(rest[n].abs().max() == 0 for n in head)                                         # the KL sends none there
    assert all(ce[n].abs().max() == 0 for n in model)                                          # the CE sends none here
    assert all(torch.allclose(full[n], rest[n], atol=1e-7) for n in model)
    _, kl_only = grads(lambda t: t["mi"])
    assert sum(kl_only[n].abs().sum() for n in model) > 0                                      # the KL reaches the denoiser
    with pytest.raises(ValueError, match="trains its head on genre labels"): obj(*args)


# ---- the one constructor, training and checkpoints
def test_mi_term_builds_the_named_form_sized_for_the_config():
    c = Config.from_preset("toy", I=True)
    code, vsd = mi_term(c), mi_term(c.replace(mi_form="vsd"))
    assert type(code) is MILoss and type(vsd) is VSDLoss
    assert code.past_head.length == c.past_len and code.future_head.length == c.future_len and vsd.head.dim == c.motion_dim
    past, fut = torch.randn(4, c.past_len, c.motion_dim), torch.randn(4, c.future_len, c.motion_dim)
    assert code(past, fut).ndim == 0 and vsd(past, fut).ndim == 0
    assert mi_term(c, detach_mismatched=True).detach_mismatched
    with pytest.raises(ValueError, match="mi_form must be one of"): mi_term(SimpleNamespace(mi_form="js"))


def test_training_objective_and_shape_checks_use_the_same_constructor():
    from longdancediff.train import TrainObjective
    from longdancediff.checkpoints import expected_shapes
    c = Config.from_preset("toy", I=True, d_model=32, n_layers=1, ff_dim=64)
    for form, cls in (("code", MILoss), ("vsd", VSDLoss), ("kl", KLLoss)):
        cf = c.replace(mi_form=form)
        obj = TrainObjective(cf)
        assert type(obj.mi) is cls
        shapes = {k: tuple(v.shape) for k, v in obj.mi.state_dict().items()}
        assert expected_shapes(cf)[1] == shapes
        B = 4
        terms = obj(torch.randn(B, c.music_len, c.music_dim), torch.randn(B, c.past_len, c.motion_dim),
                    torch.randn(B, c.future_len, c.motion_dim), torch.randint(0, c.T, (B,)), torch.randn(B, c.future_len, c.motion_dim),
                    genre=torch.randint(0, 10, (B,)))
        assert torch.isfinite(terms["mi"]) and torch.isfinite(terms["loss"])
        assert ("mi_ce" in terms) == (form == "kl")
    assert expected_shapes(c.replace(I=False))[1] is None


DEMO = Path(__file__).resolve().parents[1] / "benchmarks" / "models" / "demo_full.pt"   # stored before mi_form existed


@pytest.mark.skipif(not DEMO.exists(), reason="the full-attention demo checkpoint is not in this checkout")
def test_demo_checkpoint_loads_as_code_form_and_samples_as_before():
    from longdancediff.checkpoints import load_checkpoint, load_model, expected_shapes
    from longdancediff.model import sample_future
    ck = load_checkpoint(DEMO)
    c = ck["config"]
    assert c.I and c.mi_form == "code" and ck["mi"] is None                  # a stored config without mi_form means "code"
    assert set(expected_shapes(c)[1]) == {k for k in MILoss.from_config(c).state_dict()}
    m, c, _ = load_model(DEMO)
    g = torch.Generator().manual_seed(0)
    music = torch.randn(2, c.music_len, c.music_dim, generator=g)
    past = 0.5 * torch.randn(2, c.past_len, c.motion_dim, generator=g)
    x = sample_future(m, music, past, steps=5, generator=torch.Generator().manual_seed(1))
    # recorded with the code before the MI term had two forms
    assert x.double().sum().item() == pytest.approx(800.0478382866131, rel=1e-5)
    assert x.abs().double().sum().item() == pytest.approx(2587.024193682708, rel=1e-5)
    assert torch.allclose(x[0, 0, :4], torch.tensor([0.4403204321861267, -0.0035450258292257786, 0.1350450962781906,
                                                     0.02149488776922226]), atol=1e-5)


def test_a_vsd_run_stores_its_frozen_head_under_mi_and_loads(tmp_path):
    from longdancediff import train as T
    from longdancediff.toy import toy_data_dir
    base = Path(os.environ["LDD_CACHE"]) if os.environ.get("LDD_CACHE") else tmp_path / "cache"
    data = toy_data_dir(n=6, seconds=6, seed=0, cache_dir=base)
    c = Config.from_preset("toy", I=True, mi_form="vsd", d_model=32, n_layers=1, ff_dim=64, batch_size=8, steps=2,
                      log_every=1, val_every=2, ckpt_every=2, warmup_steps=1)
    T.train(c, data, tmp_path / "run", progress=False, cache_dir=base / "features")
    ck = T.load_checkpoint(tmp_path / "run")
    assert ck["config"].mi_form == "vsd" and set(ck["mi"]) == set(VSDLoss.from_config(c).state_dict())
    torch.manual_seed(c.seed)
    assert all(torch.equal(v, ck["mi"][k]) for k, v in T.TrainObjective(c).mi.state_dict().items())   # frozen: unchanged
