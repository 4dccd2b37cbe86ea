"The prepared GPU check: its comparisons are exact where nothing differs, its bounds fail what exceeds them, and it says when there is no GPU."
import pytest
import torch
from script_module import load_script


def gpu_check(): return load_script("benchmarks/gpu_check.py")


def test_relative_difference_is_against_the_reference():
    mod = gpu_check()
    assert mod.rel([1.0, 2.0], [1.0, 2.0]) == 0
    assert mod.rel([1.0, 2.2], [1.0, 2.0]) == pytest.approx(0.1)        # 0.2 off a reference whose largest value is 2
    assert mod.rel([0.0], [0.0]) == 0                                     # no division by zero


def test_training_twice_on_one_device_gives_the_same_losses(tmp_path):
    "The baseline of the device comparison: without that, a GPU difference could be the run's own noise."
    mod = gpu_check()
    out = mod.check_train(torch.device("cpu"), 2, tmp_path)
    assert len(out["loss_cpu"]) == 2 and all(x > 0 for x in out["loss_cpu"])
    assert out["train fp32"] == 0 and out["checkpoint"] == 0
    assert out["loss_fp32"] == out["loss_cpu"]


def result(train_fp32: float) -> dict:
    m = {"cpu": "test CPU", "torch": torch.__version__, "cuda": None, "bf16": False, "backends_training": {}, "backends_sampling": {}}
    return {"machine": m, "train": {"steps": 2, "train fp32": train_fp32, "checkpoint": 0.0},
            "sample": {"seconds": 1.0, "sample fp32": 0.0, "wall_cpu_s": 0.1, "wall_fp32_s": 0.1},
            "throughput": [], "speed": {"chunks": 60, "full fp32 chunk_s": 1.0}}


def test_a_difference_over_its_bound_fails(capsys):
    mod = gpu_check()
    assert mod.report(result(mod.BOUNDS["train fp32"] / 2)) == []
    assert mod.report(result(mod.BOUNDS["train fp32"] * 2)) == ["train fp32"]
    assert "FAIL" in capsys.readouterr().out


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has a CUDA GPU")
def test_without_a_gpu_it_says_so(tmp_path):
    mod = gpu_check()
    with pytest.raises(SystemExit, match="torch sees no CUDA GPU here .*use --device cpu"):
        mod.main(["--device", "cuda", "--out", str(tmp_path / "r.json")])
    assert not (tmp_path / "r.json").exists()
