"""The small versions of the studies behind the bundled model: benchmarks/experiments/motion_sweep.py (training-length curve,
guidance choice) and benchmarks/experiments/seam_check.py (fidelity at low noise, the seam jump), end to end in seconds."""
import json
import math

import pytest
import torch

from script_module import load_script


@pytest.fixture(scope="module")
def sweep(): return load_script("benchmarks/experiments/motion_sweep.py")


@pytest.fixture(scope="module")
def seam(): return load_script("benchmarks/experiments/seam_check.py")


@pytest.fixture(scope="module")
def toy(tmp_path_factory):
    from longdancediff.toy import make_toy_dataset
    return make_toy_dataset(tmp_path_factory.mktemp("toy") / "toy_data", n=4, seconds=6, seed=0, progress=False)


@pytest.fixture
def keep_threads():
    n = torch.get_num_threads()
    yield
    torch.set_num_threads(n)


def test_the_rule_counts_targets_then_breaks_ties(sweep):
    pair = lambda **kw: dict(dict(speed_ratio=1.0, glitch_rate=0.0, seam_ratio=1.0, foot_sliding_ratio=1.0,
                                  freezing=0.0, beat_align_ratio=1.0), **kw)
    row = lambda w, **kw: dict(guidance=w, pairs=[pair(**kw)])
    # w 1 is slow (misses speed), w 4 glitches and jumps at seams (misses two): w 1 meets the most
    ch = sweep.choose([row(1.0, speed_ratio=0.5), row(4.0, glitch_rate=0.02, seam_ratio=2.0)])
    assert ch["chosen"] == 1.0 and ch["missed_by_chosen"] == ["speed_ratio"]
    assert [t["n_met"] for t in ch["table"]] == [5, 4]
    # both meet every target: the one closer to the data's speed and seams wins; an exact tie goes to the smaller w
    assert sweep.choose([row(2.0, speed_ratio=1.2), row(3.0, speed_ratio=1.05)])["chosen"] == 3.0
    assert sweep.choose([row(3.0, speed_ratio=1.1), row(2.0, speed_ratio=1 / 1.1)])["chosen"] == 2.0
    assert sweep.score(1.0, 1.0) == 0 and sweep.score(2.0, 0.5) == pytest.approx(2 * math.log(2))


def test_weights_and_checkpoint_order(sweep, tmp_path):
    import argparse
    assert sweep.weights("1,2.5,4") == [1.0, 2.5, 4.0] and sweep.weights("model") == [None]
    for bad in ("a", "-1", "inf"):
        with pytest.raises(argparse.ArgumentTypeError): sweep.weights(bad)
    for n in ("snap_1200.pt", "snap_300.pt", "checkpoint.pt"): (tmp_path / n).write_bytes(b"x")
    assert [p.name for p in sweep.expand([str(tmp_path / n) for n in ("checkpoint.pt", "snap_1200.pt", "snap_300.pt")])] \
        == ["snap_300.pt", "snap_1200.pt", "checkpoint.pt"]                     # by step; the final checkpoint last
    with pytest.raises(SystemExit, match="no such checkpoint"): sweep.expand([str(tmp_path / "missing.pt")])


def test_small_sweep_records_each_checkpoint_and_weight(sweep, tmp_path, capsys, keep_threads):
    from longdancediff.cli import bundled_checkpoint
    ck = str(bundled_checkpoint())
    sweep.main([ck, "--guidance", "1,4", "--songs", "2", "--seeds", "1", "--seconds", "2", "--toy-n", "2",
                "--toy-seconds", "2", "--choose", "--out", str(tmp_path / "s.json")])
    out = capsys.readouterr().out
    assert "[guidance rule]" in out and "chosen: w = " in out
    r = json.loads((tmp_path / "s.json").read_text())
    assert [row["guidance"] for row in r["rows"]] == [1.0, 4.0] and all(len(row["pairs"]) == 2 for row in r["rows"])
    from longdancediff.checkpoints import load_checkpoint
    assert r["rows"][0]["step"] == load_checkpoint(ck)["step"]
    assert r["choice"]["chosen"] in (1.0, 4.0) and r["meta"]["command"].startswith("python benchmarks/experiments/motion_sweep.py")
    for row in r["rows"]:
        m, h = row["speed_ratio"][:2]
        assert m > 0 and h >= 0


def test_seam_check_on_a_tiny_dataset(seam, toy, tmp_path, capsys, keep_threads):
    from longdancediff.cli import bundled_checkpoint
    seam.main([str(bundled_checkpoint()), "--data", str(toy), "--split", "train", "--windows", "3", "--steps", "2",
               "--out", str(tmp_path / "c.json")])
    assert "x0 at t =   0" in capsys.readouterr().out
    r = json.loads((tmp_path / "c.json").read_text())["rows"][0]
    from longdancediff.config import READOUTS
    assert r["windows"] == 3 and r["steps"] == 2 and r["readout"] in READOUTS
    assert [f["t"] for f in r["fidelity"]] == list(seam.NOISE_STEPS)
    s = r["seam"]
    assert all(s[k][0] >= 0 for k in ("first", "inside", "truth_first", "truth_inside", "past"))


def test_speeds_of_a_known_motion(seam):
    import numpy as np
    j = np.zeros((1, 4, 24, 3)); j[0, :, :, 0] = np.arange(4)[:, None] * 0.01      # 1 cm a frame along x
    np.testing.assert_allclose(seam.speeds(j, 60.0), [[0.6, 0.6, 0.6]])


@pytest.fixture(scope="module")
def probe(): return load_script("benchmarks/experiments/rollout_probe.py")


def test_block_speeds_split_seams_from_insides(probe):
    import numpy as np
    from types import SimpleNamespace
    c = SimpleNamespace(future_len=4, fps=60.0)
    x = np.repeat(np.arange(4) * 0.1, 4)                     # held still inside each 4-frame chunk, 10 cm at each seam
    j = np.zeros((16, 24, 3)); j[:, :, 0] = x[:, None]
    (b,) = probe.by_block(j, c, block_s=16 / 60)
    assert math.isclose(b["seam"], 6.0) and b["inside"] == 0.0    # 0.1 m in one frame at 60 fps; nothing between


def test_rollout_probe_on_a_tiny_dataset(probe, toy, tmp_path, capsys, keep_threads):
    from longdancediff.cli import bundled_checkpoint
    probe.main([str(bundled_checkpoint()), "--data", str(toy), "--songs", "1", "--seeds", "2", "--seconds", "2",
                "--at", "1", "--block", "1", "--out", str(tmp_path / "p.json")])
    assert "after its own past" in capsys.readouterr().out
    r = json.loads((tmp_path / "p.json").read_text())["rows"][0]
    assert r["pairs"] == 2 and len(r["blocks"]) == 2 and r["at_s"] == 1.0
    assert all(b["seam"][0] >= 0 and b["inside"][0] >= 0 for b in r["blocks"])
    assert r["own_past_inside"][0] > 0 and r["real_past_inside"][0] > 0
