"""The hostile-input contract, one test per case of `tests/hostile_cases.py` (named class-case).

Every loader, writer and command must refuse crafted input with one clear line (exit 1, or 2 for command-line
syntax), write and delete nothing it was not asked to, and stay within seconds and a few hundred MB. Cases of class
`resources` run in a child process whose wall time and peak memory are measured; the rest run `cli.main` in this
process. `python benchmarks/perf/hostile.py` prints the same catalogue as a table.
"""
import os, sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
import hostile_cases as H


@pytest.fixture(scope="session")
def world(tmp_path_factory):
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("LDD_CACHE", str(tmp_path_factory.getbasetemp() / "hostile-cache"))
        yield H.build_world(tmp_path_factory.mktemp("hostile-world"))


@pytest.mark.parametrize("case", H.selected(), ids=lambda c: c.id)
def test_hostile(case, world, tmp_path):
    spec, r = H.run_case(case, world, tmp_path / "case")
    if spec.skip: pytest.skip(spec.skip)
    problems = H.judge(spec, r, world)
    assert not problems, f"{case.id}: " + "; ".join(problems)


# ---------------------------------------------------------------- the checks themselves

def _spec(**kw): return H.Spec(argv=["x"], **kw)

def test_judge_accepts_a_clean_refusal():
    r = H.Result(code=1, err="longdancediff dance: error: /a/song.wav: truncated: 10 of 20 frames\n", wall=1.0)
    assert H.judge(_spec(names=("song.wav",), must=("truncated",)), r) == []

@pytest.mark.parametrize("err, code, want", [
    ("Traceback (most recent call last):\n  File x\nKeyError: 'a'\n", 1, "lines on stderr"),
    ("longdancediff dance: internal error: KeyError: 'a' (rerun with --debug for the traceback)\n", 1, "internal error"),
    ("longdancediff dance: error: something is wrong\n", 1, "names none of"),
    ("longdancediff dance: error: /a/song.wav: bad\n", 0, "exit 0"),
    ("", 1, "0 lines on stderr"),
    ("warning: x\nlongdancediff dance: error: /a/song.wav: bad\n", 1, "2 lines"),
])
def test_judge_flags_misbehaviour(err, code, want):
    problems = H.judge(_spec(names=("song.wav",)), H.Result(code=code, err=err, wall=1.0))
    assert any(want in p for p in problems), problems

def test_judge_flags_time_and_memory():
    w = H.World(*[Path(".")] * 10, baseline_rss_mb=300.0)
    problems = H.judge(_spec(), H.Result(code=1, err="longdancediff x: error: a\n", wall=30.0, cpu=25.0, rss_mb=900.0), w)
    assert any("took 25.0 s of CPU" in p for p in problems) and any("peak RSS 900 MB" in p for p in problems)

def test_snapshots_see_new_changed_and_deleted_files(tmp_path):
    (tmp_path / "keep").write_text("a"); (tmp_path / "edit").write_text("a"); (tmp_path / "gone").write_text("a")
    before = H.snapshot(tmp_path)
    (tmp_path / "edit").write_text("b"); (tmp_path / "gone").unlink(); (tmp_path / ".ldd-1-ab.tmp.npz").write_text("")
    (tmp_path / "out").mkdir(); (tmp_path / "out" / "x").write_text("")
    problems = " ".join(H.compare(before, H.snapshot(tmp_path), writes=("out",)))
    assert "wrote 1 path(s): .ldd-1-ab.tmp.npz" in problems and "deleted 1 path(s): gone" in problems
    assert "changed 1 file(s): edit" in problems and "out" not in problems.replace("path(s)", "")

def test_child_runs_are_measured(tmp_path):
    r = H.run_child(["--version"], tmp_path, {})
    assert r.code == 0 and "longdancediff" in r.out + r.err and 10 < r.rss_mb < 2000 and r.wall < 60

def test_a_childs_peak_memory_is_its_own(tmp_path):
    "A large parent does not make its children look large (ru_maxrss would report the parent's 800 MB here)."
    if H.proc_kb("self", "VmHWM") is None: pytest.skip("no procfs")
    ballast = np.ones(100 << 20)                                  # 800 MB, touched
    r = H.run_child(["--version"], tmp_path, {})
    assert r.code == 0 and ballast.sum() > 0
    assert 5 < r.rss_mb < 400, r.rss_mb                           # `--version` imports no torch: tens of MB

def test_memory_limits_are_per_command():
    w = H.World(*[Path(".")] * 10, baseline_rss_mb=250.0, baseline_train_rss_mb=350.0)
    assert H.rss_baseline(w, ["train", "--data", "x"]) == 350.0 and H.rss_baseline(w, ["dance"]) == 250.0
    assert H.rss_limit(w, ["train"]) - H.rss_limit(w, ["render"]) == 100.0

def test_crafted_files_declare_what_they_say(tmp_path):
    import numpy as np, soundfile as sf
    (tmp_path / "a.npy").write_bytes(H.npy_header((2**40,)))
    with open(tmp_path / "a.npy", "rb") as fh:
        np.lib.format.read_magic(fh); assert np.lib.format.read_array_header_1_0(fh)[0] == (2**40,)
    (tmp_path / "w.wav").write_bytes(H.wav_bytes(100, bytes(200)))
    assert sf.info(str(tmp_path / "w.wav")).frames == 100

def test_every_class_has_cases_and_names_are_unique():
    ids = [c.id for c in H.CASES]
    assert len(ids) == len(set(ids))
    assert {c.cls for c in H.selected()} == set(H.CLASSES)
