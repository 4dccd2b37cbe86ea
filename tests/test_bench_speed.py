"""benchmarks/perf/bench_speed.py: the default's ratio to EDGE (the timings stubbed, a stand-in decoder for EDGE's checkout),
and the scaling rows on tiny dances in child processes (seconds)."""
import json

import pytest
import torch

from script_module import load_script


@pytest.fixture(scope="module")
def bench(): return load_script("benchmarks/perf/bench_speed.py")


STAND_IN = '''import torch
class DanceDecoder(torch.nn.Module):
    "A stand-in with the constructor and guided_forward of EDGE's decoder (the test times nothing)."
    def __init__(self, **kw):
        super().__init__(); self.kw = kw; self.lin = torch.nn.Linear(1, 1)
    def guided_forward(self, x, cond, t, weight): return x
'''


def test_the_default_is_what_generate_does(bench):
    from longdancediff.model import Config, resolve_precision
    c = Config.from_preset("paper")
    d = bench.default_setting()
    assert d == (c.sampler, resolve_precision(c.sample_precision, "cpu"), c.sample_steps, (c.sample_refresh, c.sample_refresh_late))
    assert bench.default_name() == bench.setting_name(d[0], d[1], True, d[2], d[3])


def test_the_default_against_edge(bench, tmp_path, monkeypatch, capsys):
    (tmp_path / "edge" / "model").mkdir(parents=True)
    (tmp_path / "edge" / "model" / "model.py").write_text(STAND_IN)
    (tmp_path / "edge" / "model" / "__init__.py").write_text("")
    timed = []
    monkeypatch.setattr(bench, "chunk_seconds", lambda dm, n, p, r, smp="ddim", f=(1, 1): timed.append((smp, p, n, f)) or 0.01)
    monkeypatch.setattr(bench, "best", lambda f, n: 0.02)                      # EDGE: 0.02 s a step
    monkeypatch.setattr(bench, "whole_dance", lambda dm, *a: 0.9)
    monkeypatch.setattr(bench, "edge_dance", lambda *a: 1.2)
    import sys
    monkeypatch.setattr(sys, "path", list(sys.path))                          # edge_net puts the checkout on the path
    for m in [m for m in sys.modules if m == "model" or m.startswith("model.")]: monkeypatch.delitem(sys.modules, m)
    threads = torch.get_num_threads()
    try:
        r = bench.main(["--edge", str(tmp_path / "edge"), "--no-cli", "--default-only", "--rounds", "1", "--full", "1",
                        "--out", str(tmp_path / "r.json")])
    finally: torch.set_num_threads(threads)
    for m in [m for m in sys.modules if m == "model" or m.startswith("model.")]: del sys.modules[m]
    out = capsys.readouterr().out
    d = bench.default_setting()
    assert timed == [(d[0], d[1], d[2], d[3])]                                # the default alone, once
    name = bench.default_name()
    assert f"[default] {name} (generate with no options, on this CPU) takes 0.60 times EDGE's" in out
    assert "whole dances, nothing extrapolated: 0.75 in 1 round(s)" in out and "[forward]" not in out
    stored = json.loads((tmp_path / "r.json").read_text())
    assert stored["dance"]["default"] == name and stored["dance"]["ratio"] == {name: pytest.approx(0.6)}
    assert stored["dance"]["full"] == dict(ours_s=[0.9], edge_s=[1.2], prefix_s=[])
    assert stored["meta"]["command"].startswith("python benchmarks/perf/bench_speed.py --edge")


def test_scaling_rows(bench, tmp_path, capsys):
    threads = torch.get_num_threads()
    try:
        r = bench.main(["--no-speed", "--no-cli", "--scaling", "--scaling-models", "paper", "--scaling-seconds", "0.4", "0.8",
                        "--scaling-paper-steps", "1", "--out", str(tmp_path / "s.json")])
        one = bench.scaling_run("bundled", 0.5)                               # in this process: the bundled model's own steps
    finally: torch.set_num_threads(threads)
    out = capsys.readouterr().out
    assert "NOTE: the paper preset runs 1 sampling steps a chunk here, not its default 50" in out
    assert "CPU seconds per second of dance" in out and "peak memory" in out
    rows = json.loads((tmp_path / "s.json").read_text())["scaling"]
    assert [(x["model"], x["seconds"], x["chunks"], x["steps"]) for x in rows] == [("paper", 0.4, 2, 1), ("paper", 0.8, 3, 1)]
    for x in rows:
        assert x["frames"] == round(x["seconds"] * 60) and len(x["chunk_s"]) == x["chunks"]
        assert x["peak_kb"] >= x["before_kb"] > 0 and x["wall_s"] > 0 and x["cpu_s"] > 0
        assert x["wall_per_s"] == pytest.approx(x["wall_s"] / x["seconds"])
        assert x["music_kb"] == pytest.approx(x["frames"] * 438 * 4 / 1024)      # the paper preset's 438-d features
    from longdancediff.model import Config
    assert one["model"] == "bundled" and one["steps"] == Config.from_preset("demo").sample_steps and one["chunks"] == 2


def test_options_are_checked(bench, tmp_path, capsys):
    for bad in (["--scaling-seconds", "0"], ["--scaling-paper-steps", "0"], ["--scaling-models", "huge"],
                ["--edge", str(tmp_path)], ["--threads", "0"]):
        with pytest.raises(SystemExit) as e: bench.main(bad)
        assert e.value.code == 2, bad
    capsys.readouterr()
