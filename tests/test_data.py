"""Motion representation, normalizer and kinematic beats: failure cases and checks that do not belong in `02_data`."""
import numpy as np
import pytest
import torch

from longdancediff import data as D
from longdancediff.skeleton import axis_angle_to_matrix, forward_kinematics

# ---------------------------------------------------------------- representation

def test_round_trip_recovers_rotations_translation_and_joints():
    rng = np.random.default_rng(0)
    poses = rng.normal(scale=1.5, size=(3, 40, 24, 3)).astype(np.float32)
    trans = rng.normal(size=(3, 40, 3)).astype(np.float32)
    x = D.encode_motion(poses, trans)
    assert x.shape == (3, 40, 295) and x.dtype == np.float32
    p2, t2, j2 = D.decode_motion(x, return_joints=True)
    np.testing.assert_allclose(axis_angle_to_matrix(torch.from_numpy(p2)).numpy(),
                               axis_angle_to_matrix(torch.from_numpy(poses)).numpy(), atol=1e-4)
    np.testing.assert_allclose(t2, trans, atol=1e-6)
    ref = forward_kinematics(torch.from_numpy(poses), torch.from_numpy(trans))[0].numpy()
    np.testing.assert_allclose(j2, ref, atol=1e-4)
    rep = D.MotionRep()
    np.testing.assert_allclose(rep.part(x, "positions"), ref, atol=1e-5)


def test_velocities_are_backward_differences_with_frame0_copied():
    rng = np.random.default_rng(1)
    poses, trans = rng.normal(size=(10, 72)).astype(np.float32), rng.normal(size=(10, 3)).astype(np.float32)
    x = D.encode_motion(poses, trans, fps=30.0)
    rep = D.MotionRep()
    pos, vel = rep.part(x, "positions"), rep.part(x, "velocities")
    np.testing.assert_allclose(vel[1:], (pos[1:] - pos[:-1]) * 30.0, atol=1e-4)
    np.testing.assert_array_equal(vel[0], vel[1])


def test_encode_is_differentiable_through_rotations():
    poses = torch.randn(5, 24, 3, requires_grad=True)
    x = D.encode_motion(poses, torch.zeros(5, 3))
    x[..., D.MotionRep().slices["positions"]].square().sum().backward()
    assert torch.isfinite(poses.grad).all() and poses.grad.abs().sum() > 0


def test_encode_rejects_bad_shapes():
    with pytest.raises(ValueError, match="at least 2 frames"):
        D.encode_motion(np.zeros((1, 24, 3)), np.zeros((1, 3)))
    with pytest.raises(ValueError, match="expected 295"):
        D.decode_motion(torch.zeros(2, 3, 290))


# ---------------------------------------------------------------- normalizer

def test_normalizer_constant_dims_and_checkpoint_round_trip(tmp_path):
    rng = np.random.default_rng(2)
    X = rng.normal(5.0, 3.0, size=(400, 6)); X[:, 4] = -2.5
    n = D.Normalizer.fit(X)
    assert n.constant.tolist() == [False] * 4 + [True, False]
    Z = n.normalize(X)
    assert np.abs(Z[:, 4]).max() == 0.0
    np.testing.assert_allclose(n.denormalize(Z), X, atol=1e-9)
    torch.save({"norm": n.state_dict()}, tmp_path / "ckpt.pt")
    sd = torch.load(tmp_path / "ckpt.pt", weights_only=True)["norm"]
    n2 = D.Normalizer.from_state_dict(sd)
    np.testing.assert_array_equal(n2.normalize(X), Z)
    n3 = D.Normalizer.load(n.save(tmp_path / "stats.npz"))
    np.testing.assert_array_equal(n3.constant, n.constant)
    Zt = n.normalize(torch.from_numpy(X).float())
    assert Zt.dtype == torch.float32
    np.testing.assert_allclose(Zt.numpy(), Z, atol=1e-5)


def test_normalizer_rejects_bad_statistics():
    with pytest.raises(ValueError, match="finite"):
        D.Normalizer([0.0, np.nan], [1.0, 1.0])
    with pytest.raises(ValueError, match="differ in size"):
        D.Normalizer([0.0], [1.0, 1.0])


def test_normalizer_files_are_checked_before_loading(tmp_path):
    n = D.Normalizer.fit(np.random.default_rng(0).normal(size=(50, 4)))
    p = n.save(tmp_path / "n.npz")
    np.testing.assert_array_equal(D.Normalizer.load(p).mean, n.mean)
    with pytest.raises(FileExistsError, match="n.npz: already exists"):
        n.save(p, overwrite=False)
    np.savez(tmp_path / "other.npz", a=np.zeros(3))
    with pytest.raises(ValueError, match="other.npz: not a normalizer file"):
        D.Normalizer.load(tmp_path / "other.npz")
    huge = tmp_path / "huge.npz"
    import zipfile
    with zipfile.ZipFile(huge, "w") as z:
        with z.open("mean.npy", "w") as fh:
            np.lib.format.write_array_header_1_0(fh, {"descr": "<f8", "fortran_order": False, "shape": (10**10,)})
    with pytest.raises(ValueError, match="huge.npz"):
        D.Normalizer.load(huge)
    np.savez(tmp_path / "nan.npz", mean=np.zeros(3), std=np.ones(3), eps=np.array(np.nan))
    with pytest.raises(ValueError, match="nan.npz: Normalizer eps must be a finite number"):
        D.Normalizer.load(tmp_path / "nan.npz")
    with pytest.raises(IsADirectoryError):
        D.Normalizer.load(tmp_path)


# ---------------------------------------------------------------- kinematic beats
def test_kinematic_beats_are_the_stops_of_a_stepping_body():
    u = np.arange(300) - 0.5
    J = np.zeros((300, 24, 3)); J[..., 0] = (u / 30 - np.sin(2 * np.pi * u / 30) / (2 * np.pi))[:, None]
    assert D.kinematic_beats(J).tolist() == list(range(30, 300, 30))
    assert D.kinematic_beats(J, sigma=0).tolist() == list(range(30, 300, 30))
    assert len(D.kinematic_beats(np.zeros((50, 24, 3)))) == 0            # a body that never moves has no beats



# ---------------------------------------------------------------- names that moved out of this module
def test_moved_names_still_import_from_data():
    from longdancediff import aist, toy, windows
    from longdancediff.data import AISTPP, DanceWindows, make_toy_dataset, safe_pickle_load   # the old import paths
    assert (AISTPP, safe_pickle_load) == (aist.AISTPP, aist.safe_pickle_load)
    assert make_toy_dataset is toy.make_toy_dataset and DanceWindows is windows.DanceWindows
    for name, module in D._MOVED.items():
        assert getattr(D, name) is getattr({"aist": aist, "toy": toy, "windows": windows}[module], name), name
    assert set(D._MOVED) == set(aist.__all__) | set(toy.__all__) | set(windows.__all__)
    with pytest.raises(AttributeError, match="no attribute 'encode'"):
        D.encode
