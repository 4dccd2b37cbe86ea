"""Skeleton facts and failure cases that do not belong in the notebook."""
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from longdancediff import skeleton as sk

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data" / "smpl_skeleton.json"


@pytest.mark.skipif(not SHARED.exists(), reason="shared/ is not beside this checkout")
def test_packaged_skeleton_matches_shared_facts():
    ref = json.loads(SHARED.read_text())
    assert list(sk.JOINT_NAMES) == ref["joint_names"]
    assert list(sk.SMPL_PARENTS) == ref["parents"]
    np.testing.assert_allclose(sk.SMPL_OFFSETS, np.asarray(ref["offsets"], dtype=np.float32))


def test_rest_pose_is_a_standing_body():
    j = sk.rest_joints()
    names = sk.JOINT_NAMES
    assert j[names.index("head"), 1] > j[names.index("neck"), 1] > 0 > j[names.index("left_knee"), 1]
    assert j[names.index("left_wrist"), 0] > 0 > j[names.index("right_wrist"), 0]   # +x is the body's left
    assert j[names.index("left_foot"), 2] > j[names.index("left_ankle"), 2]        # toes point forward (+z)


def test_fk_rejects_mismatched_translation():
    with pytest.raises(ValueError, match=r"trans: shape \(4, 3\) does not match"):
        sk.forward_kinematics(torch.zeros(5, 24, 3), torch.zeros(4, 3))


@pytest.mark.parametrize("dtype", [np.float16, np.float32, np.float64])
def test_fk_numpy_in_numpy_out(dtype):
    rot = np.random.default_rng(0).normal(size=(3, 24, 3)).astype(dtype)
    J, G = sk.forward_kinematics(rot, np.zeros((3, 3), dtype=dtype))
    assert isinstance(J, np.ndarray) and isinstance(G, np.ndarray)
    assert J.dtype == (np.float64 if dtype == np.float64 else np.float32)
    ref = sk.forward_kinematics(torch.from_numpy(rot.astype(np.float64)))[0].numpy()
    np.testing.assert_allclose(J, ref, atol=1e-5 if dtype != np.float16 else 1e-6)


def test_fk_refuses_bad_input_by_name():
    with pytest.raises(ValueError, match=r"rot: shape \(5, 24\) is not"):
        sk.forward_kinematics(np.zeros((5, 24)))
    with pytest.raises(ValueError, match="rot: contains NaN or inf"):
        sk.forward_kinematics(np.full((2, 24, 3), np.inf))
    with pytest.raises(ValueError, match="trans: contains NaN"):
        sk.forward_kinematics(np.zeros((2, 24, 3)), np.full((2, 3), np.nan))
    with pytest.raises(ValueError, match=r"offsets: expected shape \(24, 3\)"):
        sk.forward_kinematics(np.zeros((2, 24, 3)), offsets=np.zeros((23, 3)))
    with pytest.raises(TypeError, match="rot: expected a float array"):
        sk.forward_kinematics(np.array([["a"] * 3] * 24))


@pytest.mark.parametrize("fn,tail", [(sk.axis_angle_to_matrix, 3), (sk.axis_angle_to_quaternion, 3),
                                     (sk.axis_angle_to_rot6d, 3), (sk.quaternion_to_axis_angle, 4),
                                     (sk.rot6d_to_axis_angle, 6), (sk.quaternion_to_matrix, 4)])
@pytest.mark.parametrize("scale", [0.0, 1e-30, 1e-7, 1e4 + 1, 1e12, 1e30, 3e38])
def test_rotations_never_nan_for_finite_input(fn, tail, scale):
    x = np.random.default_rng(1).normal(size=(64, tail))
    x = (x / np.abs(x).max() * scale).astype(np.float32)             # finite float32, the largest entry = scale
    out = fn(x)
    assert isinstance(out, np.ndarray) and np.isfinite(out).all()


def test_huge_angle_is_wrapped_to_the_same_rotation():
    axis = torch.tensor([0.0, 0.6, 0.8], dtype=torch.float64)
    angle = 2 * np.pi * 3000 + 0.5                                    # over AA_WRAP: wrapped, same rotation
    torch.testing.assert_close(sk.axis_angle_to_matrix(axis * angle), sk.axis_angle_to_matrix(axis * 0.5), atol=1e-8, rtol=0)


def test_rotations_refuse_wrong_shapes_and_nan():
    with pytest.raises(ValueError, match=r"q: expected shape \(\.\.\., 4\), got \(2, 3\)"):
        sk.quaternion_to_matrix(torch.zeros(2, 3))
    with pytest.raises(ValueError, match="R: contains NaN"):                     # numpy from outside is scanned
        sk.matrix_to_quaternion(np.full((3, 3), np.nan))
    with pytest.raises(ValueError, match="rot: contains NaN"):                   # and FK scans torch inputs too
        sk.forward_kinematics(torch.full((2, 24, 3), float("nan")))
    assert torch.isnan(sk.matrix_to_quaternion(torch.full((3, 3), float("nan")))).all()   # torch inside the model: NaN in, NaN out


def test_speeds_and_contacts_check_their_numbers():
    j = np.zeros((5, 24, 3), dtype=np.float32)
    with pytest.raises(ValueError, match="fps must be a finite number"):
        sk.joint_speeds(j, fps=float("nan"))
    with pytest.raises(ValueError, match="fps must be"):
        sk.foot_contacts(j, fps=0)
    with pytest.raises(ValueError, match="joints: expected shape"):
        sk.foot_contacts(np.zeros((5, 23, 3)))
    with pytest.raises(ValueError, match="gender must be"):
        sk.SMPLBody("/nonexistent", gender="../etc")


def test_fk_matches_independent_matrix_chain():
    """Forward kinematics against a per-joint implementation with roma's rotation matrices."""
    roma = pytest.importorskip("roma")
    torch.manual_seed(1)
    aa = torch.randn(24, 3, dtype=torch.float64)
    R = roma.rotvec_to_rotmat(aa)
    off = torch.from_numpy(sk.SMPL_OFFSETS.astype(np.float64))
    glob, pos = [None] * 24, [None] * 24
    for j in range(24):
        p = sk.SMPL_PARENTS[j]
        if p < 0:
            glob[j], pos[j] = R[j], torch.zeros(3, dtype=torch.float64)
        else:
            glob[j] = glob[p] @ R[j]
            pos[j] = pos[p] + glob[p] @ off[j]
    joints, _ = sk.forward_kinematics(aa)
    torch.testing.assert_close(joints, torch.stack(pos), atol=1e-10, rtol=0)


def test_foot_contacts_need_two_frames():
    with pytest.raises(ValueError, match="at least 2 frames"):
        sk.foot_contacts(np.zeros((1, 24, 3), dtype=np.float32))


def test_smpl_body_without_files_names_the_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="SMPL_NEUTRAL.pkl"):
        sk.SMPLBody(tmp_path)
