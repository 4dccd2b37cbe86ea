"""The stored benchmark results (benchmarks/results/): the one writer, the package fingerprint, and what each result was
measured on. `pytest -s tests/test_results.py` prints the list; a result measured on an earlier version is listed, not
failed."""
import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from script_module import ROOT, load_script

bc = load_script("benchmarks/bench_common.py")


def package_copy(tmp_path) -> Path:
    "A copy of the package's code and assets under `tmp_path`/longdancediff; returns `tmp_path`."
    shutil.copytree(ROOT / "longdancediff", tmp_path / "longdancediff", ignore=shutil.ignore_patterns("__pycache__"))
    return tmp_path


def test_fingerprint_follows_code_and_assets_not_the_index(tmp_path):
    root = package_copy(tmp_path)
    pkg = root / "longdancediff"
    fp = bc.fingerprint(pkg)
    assert re.fullmatch(r"[0-9a-f]{64}", fp) and bc.fingerprint(pkg) == fp
    (pkg / "_modidx.py").write_text("# another index\n")              # nbdev's index is no code
    (pkg / "notes.txt").write_text("not a module\n")
    assert bc.fingerprint(pkg) == fp
    sampling = pkg / "sampling.py"
    sampling.write_text(sampling.read_text() + "\n# one more line\n")
    fp2 = bc.fingerprint(pkg)
    assert fp2 != fp
    (pkg / "assets" / "demo.pt").write_bytes((pkg / "assets" / "demo.pt").read_bytes()[:-1])   # the bundled model
    assert bc.fingerprint(pkg) not in (fp, fp2)
    fp3 = bc.fingerprint(pkg)
    (pkg / "extra.py").write_text("x = 1\n")                           # a new module counts too
    assert bc.fingerprint(pkg) != fp3
    with pytest.raises(FileNotFoundError, match="not a package folder"): bc.fingerprint(tmp_path / "nowhere")


def test_a_stored_result_is_fresh_until_the_package_changes(tmp_path):
    root = package_copy(tmp_path)
    start = bc.run_start(root=root)
    assert start["fingerprint"] == bc.fingerprint(root / "longdancediff") and start["started"] and start["machine"]
    out = bc.store_result(tmp_path / "res" / "r.json", dict(command="the script's own", score=0.5), start,
                          ["--seeds", "3", "--out", "a b.json"], ROOT / "benchmarks" / "experiments" / "edge_spike.py", seeds=3)
    stored = json.loads(out.read_text())
    assert stored["score"] == 0.5 and stored["command"] == "the script's own"       # the script's fields stay as they are
    meta = stored["meta"]
    assert meta["command"] == "python benchmarks/experiments/edge_spike.py --seeds 3 --out 'a b.json'"
    assert meta["fingerprint"] == start["fingerprint"] and meta["seeds"] == 3 and meta["finished"] >= meta["started"]
    assert not list(out.parent.glob("*.tmp*"))                                       # written atomically, nothing left over
    fresh, label = bc.result_status(out, root=root)
    assert fresh and label.startswith("measured on this version of the package")
    model = root / "longdancediff" / "model.py"
    model.write_text(model.read_text() + "\n")
    fresh, label = bc.result_status(out, root=root)
    assert not fresh and label.startswith("measured with an earlier version of the package")
    assert meta["started"][:10] in label


def test_the_fingerprint_is_the_one_taken_as_the_run_began(tmp_path):
    root = package_copy(tmp_path)
    start = bc.run_start(root=root)
    f = root / "longdancediff" / "files.py"
    f.write_text(f.read_text() + "\n")                         # the code changes while the run goes on
    out = bc.store_result(tmp_path / "r.json", {"x": 1}, start)
    assert bc.result_state(out, root=root)[0] == bc.EARLIER


def test_the_writer_refuses_a_start_it_cannot_trust_and_keeps_a_measurements_meta(tmp_path):
    with pytest.raises(ValueError, match=r"r.json: start lacks .*fingerprint.*run_start"):
        bc.store_result(tmp_path / "r.json", {"x": 1}, {"started": "today"})
    with pytest.raises(TypeError, match="r.json: results must be a dict"): bc.store_result(tmp_path / "r.json", [1], None)
    assert not (tmp_path / "r.json").exists()
    old = dict(x=1, meta=dict(fingerprint="ab" * 32, commit="1234567890", started="2026-01-02T03:04:05+00:00"))
    out = bc.store_result(tmp_path / "r.json", old, None, ["--from-json", "r.json"])  # a new reading of a stored run
    meta = json.loads(out.read_text())["meta"]
    assert meta["fingerprint"] == "ab" * 32 and meta["rewritten"]["command"].endswith("--from-json r.json")
    assert bc.result_status(out) == (False, "measured with an earlier version of the package (2026-01-02)")


def test_results_from_before_the_writer(tmp_path):
    (tmp_path / "bare.json").write_text(json.dumps(dict(command="python x.py", score=1)))
    assert bc.result_state(tmp_path / "bare.json") == (bc.UNKNOWN, "measured before results recorded their package version")
    (tmp_path / "dirty.json").write_text(json.dumps(dict(code=dict(version="0.1.0", commit="f" * 40, dirty=True))))
    state, label = bc.result_state(tmp_path / "dirty.json")
    assert state == bc.UNKNOWN and "with local changes" in label and "fffffff" not in label   # no hashes in the docs
    (tmp_path / "list.json").write_text("[1, 2]")
    with pytest.raises(ValueError, match="list.json: a stored result is a JSON object"): bc.result_state(tmp_path / "list.json")
    (tmp_path / "cut.json").write_text('{"score": 1')
    with pytest.raises(ValueError, match="cut.json: not a readable JSON result"): bc.result_state(tmp_path / "cut.json")


def test_a_result_that_names_a_clean_commit_is_judged_by_that_commit(tmp_path):
    root = package_copy(tmp_path)
    git = ["git", "-C", str(root), "-c", "user.name=t", "-c", "user.email=t@example.com"]
    try:
        subprocess.run(git + ["init", "-q"], check=True, capture_output=True)
        subprocess.run(git + ["add", "longdancediff"], check=True, capture_output=True)
        subprocess.run(git + ["commit", "-q", "-m", "package"], check=True, capture_output=True)
    except (OSError, subprocess.CalledProcessError) as e: pytest.skip(f"git cannot make a repository here: {e}")
    commit = subprocess.run(git + ["rev-parse", "HEAD"], capture_output=True, text=True, check=True).stdout.strip()
    assert bc.fingerprint_at(commit, root) == bc.fingerprint(root / "longdancediff")
    assert bc.fingerprint_at("0" * 40, root) is None
    old = tmp_path / "old.json"
    old.write_text(json.dumps(dict(code=dict(version="0.1.0", commit=commit, dirty=False), date="2026-12-01T00:00:00+00:00")))
    assert bc.result_state(old, root=root) == (bc.FRESH, "measured on this version of the package (version 0.1.0, 2026-12-01)")
    start = bc.run_start(root=root)
    assert start["commit"] == commit and start["dirty"] is False and start["dirty_files"] == []
    init = root / "longdancediff" / "__init__.py"
    init.write_text(init.read_text() + "\n")
    assert bc.result_state(old, root=root)[0] == bc.EARLIER
    start = bc.run_start(root=root)
    assert start["dirty"] is True and start["dirty_files"] == ["longdancediff/__init__.py"]
    out = bc.store_result(tmp_path / "new.json", {"x": 1}, start)
    label = bc.result_status(out, root=root)[1]
    assert label.startswith("measured on this version of the package (version ") and label.endswith("with local changes to the package)")
    (root / "README.md").write_text("not the package\n")             # a change outside the package is no change of it
    subprocess.run(git + ["add", "README.md"], check=True, capture_output=True)
    subprocess.run(git + ["commit", "-q", "-am", "readme"], check=True, capture_output=True)
    (root / "README.md").write_text("changed\n")
    out = bc.store_result(tmp_path / "new.json", {"x": 1}, bc.run_start(root=root))
    assert bc.result_status(out, root=root)[1].startswith("measured on this version of the package (version ")
    assert "local changes" not in bc.result_status(out, root=root)[1]


STORING = ("perf/bench_sampling.py", "perf/bench_speed.py", "perf/gpu_check.py", "experiments/ablation.py",
           "experiments/distill_probe.py", "experiments/edge_spike.py", "experiments/first_window.py",
           "experiments/guidance_sweep.py", "experiments/mi_effect.py", "experiments/motion_sweep.py",
           "experiments/rollout_probe.py", "experiments/sampler_settings.py", "experiments/seam_check.py")
SCRIPTS = sorted((ROOT / "benchmarks").glob("*/*.py"))          # perf/ (the speed suite) and experiments/ (the studies)


def test_every_benchmark_stores_its_results_through_the_one_writer():
    "No benchmark writes a JSON file by itself; bench_train's per-process files are temporary, read back by its parent."
    assert len(SCRIPTS) > 20
    for script in SCRIPTS:
        if script.name == "bench_train.py": continue
        text = script.read_text()
        assert not re.search(r"write_text\(json\.dumps|json\.dump\(", text), f"{script.name}: stores JSON without store_result"
    for name in STORING:
        text = (ROOT / "benchmarks" / name).read_text()
        assert "store_result(" in text and "run_start()" in text, f"{name}: does not store through run_start/store_result"
        assert not re.search(r'"python benchmarks/', text), f"{name}: writes its command by hand (bench_common.command_line)"


def test_every_benchmark_has_the_one_command_line_shape():
    "`--help` from argparse, `--out PATH` where it stores a result, `--threads N` where it runs torch; no other names."
    for script in SCRIPTS:
        text = script.read_text()
        assert "argparse.ArgumentParser(" in text, f"{script.name}: no argparse command line"
        assert '"--json"' not in text and '"--output"' not in text, f"{script.name}: stores with another option than --out"
        if script.relative_to(ROOT / "benchmarks").as_posix() in STORING:
            assert '"--out"' in text, f"{script.name}: stores a result but has no --out"


def test_stored_results_are_listed_with_what_they_were_measured_on():
    table = bc.result_table()                        # every result is a readable JSON object, or this raises
    assert table, "benchmarks/results/ holds no JSON result"
    width = max(len(rel) for rel, _, _ in table)
    print(f"\nstored results in benchmarks/results/ against the package now ({bc.fingerprint()[:12]}):")
    for rel, state, label in table: print(f"  {rel:{width}s}  {state:8s} {label}")
    print("  " + ", ".join(f"{sum(s == k for _, s, _ in table)} {k}" for k in (bc.FRESH, bc.EARLIER, bc.UNKNOWN)))
    assert {s for _, s, _ in table} <= {bc.FRESH, bc.EARLIER, bc.UNKNOWN}


def test_every_stored_result_is_in_the_benchmarks_index():
    index = ROOT / "benchmarks" / "README.md"
    if not index.is_file(): pytest.skip("benchmarks/README.md (the index of the stored results) does not exist yet")
    text = index.read_text()
    missing = [rel for rel, _, _ in bc.result_table() if rel not in text]
    assert not missing, f"benchmarks/README.md does not list {missing}"
