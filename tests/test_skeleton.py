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
    with pytest.raises(ValueError, match="root translation of shape"):
        sk.forward_kinematics(torch.zeros(5, 24, 3), torch.zeros(4, 3))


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
