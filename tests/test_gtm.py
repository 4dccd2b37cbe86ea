"""Global-Trajectory Modulation (04_gtm): `without_modulation` makes every GTM of a denoiser the identity and restores it."""
import pytest
import torch

from longdancediff.gtm import GTM, TRAJ_DIM, without_modulation
from longdancediff.model import Config, Denoiser, example_inputs

torch.set_num_threads(1)


def _denoiser() -> Denoiser:
    "A toy denoiser whose GTM layers are away from the identity (as after training)."
    torch.manual_seed(0)
    m = Denoiser(Config.from_preset("toy", G=True, dropout=0.0)).eval()
    with torch.no_grad():
        for g in m.gtm_layers(): g.to_gamma.weight.normal_(0, 0.3); g.to_beta.weight.normal_(0, 0.3)
    return m


def test_identity_inside_and_restored_after():
    m = _denoiser()
    x = example_inputs(m.config)
    with torch.no_grad():
        before = m(*x)
        with without_modulation(m):
            off = m(*x)
            feats, traj = torch.randn(2, 5, m.config.d_model), torch.randn(2, 5, TRAJ_DIM)
            for g in m.gtm_layers(): assert torch.equal(g(feats, traj), feats)
        after = m(*x)
    assert (off - before).abs().max() > 1e-3          # the modulation mattered, so switching it off is visible
    assert torch.equal(after, before)


def test_same_as_identity_weights():
    "Inside the block the model computes what it would with every GTM reset to gamma = 1, beta = 0."
    m = _denoiser()
    x = example_inputs(m.config)
    with torch.no_grad():
        with without_modulation(m): off = m(*x)
        for g in m.gtm_layers(): g.reset_parameters()
        torch.testing.assert_close(m(*x), off)


def test_restored_after_an_exception():
    m = _denoiser()
    x = example_inputs(m.config)
    with torch.no_grad():
        before = m(*x)
        with pytest.raises(RuntimeError, match="inside"):
            with without_modulation(m): raise RuntimeError("inside")
        assert torch.equal(m(*x), before)
    assert all(not g._forward_hooks for g in m.gtm_layers())


def test_refuses_what_is_not_a_module():
    with pytest.raises(TypeError, match="nn.Module"):
        with without_modulation("demo.pt"): pass
    with without_modulation(GTM(4)) as g: assert isinstance(g, GTM)
