"The prepared GPU check: its comparisons are exact where nothing differs, its bounds fail what exceeds them, and it says when there is no GPU."
import pytest
import torch
from script_module import load_script


def gpu_check(): return load_script("benchmarks/perf/gpu_check.py")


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
    m = {"cpu": "test CPU", "torch": torch.__version__, "cuda": None, "bf16": False, "backends_training": {}, "backends_torch": {}}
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


def test_losses_are_compared_step_by_step():
    "A loss that falls tenfold must be held to its own size, not to the first step's."
    mod = gpu_check()
    assert mod.rel_each([10.0, 1.1], [10.0, 1.0]) == pytest.approx(0.1)
    assert mod.rel([10.0, 1.1], [10.0, 1.0]) == pytest.approx(0.01)    # the same numbers against the largest reference


def test_a_section_that_raises_loses_nothing_before_it(tmp_path, monkeypatch, capsys):
    "An error in one section is recorded with its traceback, the later sections still run, the JSON holds them all, exit 2."
    import json
    mod = gpu_check()
    monkeypatch.setattr(mod, "check_train", lambda device, steps, tmp: {"steps": steps, "train fp32": 0.0, "checkpoint": 0.0})
    def broken(device, seconds): raise RuntimeError("out of memory, say")
    monkeypatch.setattr(mod, "check_sample", broken)
    monkeypatch.setattr(mod, "check_throughput", lambda device, presets, quick: [])
    monkeypatch.setattr(mod, "check_speed", lambda device, edge, whole: {"chunks": 60, "full fp32 chunk_s": 1.0})
    out = tmp_path / "r.json"
    assert mod.main(["--device", "cpu", "--quick", "--out", str(out)]) == 2
    res = json.loads(out.read_text())
    assert res["errors"] == ["sample"] and "out of memory, say" in res["sample"]["error"]
    assert res["train"]["train fp32"] == 0.0 and res["speed"]["chunks"] == 60 and res["failed"] == []
    printed = capsys.readouterr().out
    assert "[sample] ERROR" in printed and "[speed]" in printed and "sections that raised: sample" in printed
