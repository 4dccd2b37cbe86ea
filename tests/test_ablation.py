"""The Table 2 harness (benchmarks/experiments/ablation.py): its statistics, its verdicts, and a tiny end-to-end run of --quick."""
import json, math

import pytest
from script_module import load_script



def load(): return load_script("benchmarks/experiments/ablation.py")


ab = load()


def test_t_interval():
    m, lo, hi = ab.t_interval([1.0, 2.0, 3.0])
    assert m == 2.0
    # t(0.975, 2) = 4.303; sd 1; n 3 -> half-width 4.303 / sqrt(3) = 2.484
    assert math.isclose(hi - m, 2.4842, rel_tol=1e-3) and math.isclose(m - lo, hi - m)
    assert ab.t_interval([5.0]) == (5.0, None, None)
    assert ab.t_interval([]) == (None, None, None)
    assert ab.t_interval([1.0, None, 3.0])[0] == 2.0          # a metric missing at one seed is left out


def test_verdict():
    assert ab.verdict(0.1, 0.5, +1) == "holds"
    assert ab.verdict(-0.5, -0.1, +1) == "opposite"
    assert ab.verdict(-0.5, -0.1, -1) == "holds"
    assert ab.verdict(-0.1, 0.5, +1) == "not resolved"
    assert ab.verdict(0.0, 0.0, -1) == "not resolved"          # no difference at all is not a finding
    assert ab.verdict(None, None, +1) == "not resolved"


def test_paired_uses_same_seed():
    on = {"0": {"Dist_k": 3.0}, "1": {"Dist_k": 5.0}, "2": {"Dist_k": 4.0}}
    off = {"0": {"Dist_k": 2.0}, "1": {"Dist_k": 4.0}, "2": {"Dist_k": 3.0}, "3": {"Dist_k": 100.0}}
    (c,) = ab.paired({"M+G+S+I": on, "M+G+S": off}, [("I", "M+G+S+I", "M+G+S", "Dist_k", +1)])
    assert c["diffs"] == [1.0, 1.0, 1.0] and c["n"] == 3 and c["agree"] == 3     # seed 3 has no partner
    assert c["lo"] == c["hi"] == 1.0 and c["verdict"] == "holds"
    assert ab.paired({"M": on}, ab.CLAIMS) == []                                  # rows not run: no claims


def test_claims_name_real_rows_and_metrics():
    names = [r for r, _ in ab.HARNESS_ROWS]
    for sw, on, off, k, sign in ab.all_claims(names):
        base_on, base_off = on.replace(ab.NF, ""), off.replace(ab.NF, "")
        assert base_on in names and base_off in names and k in ab.METRICS and sign in (-1, 0, 1)
        assert (sign == 0) == sw.startswith("prefix")      # only the prefix comparison claims no direction
        if sw in "MGSI":             # a switch claim compares rows that differ in that switch only
            a, b = dict(ab.HARNESS_ROWS)[on], dict(ab.HARNESS_ROWS)[off]
            assert [x for x in "MGSI" if a[x] != b[x]] == [sw] and a[sw]


def test_quick_run_end_to_end(tmp_path, capsys):
    res = ab.main(["--quick", "--steps", "2", "--seconds", "2", "--rows", "none", "M+G+S+I", "--jobs", "1",
                   "--out", str(tmp_path)])
    out = capsys.readouterr().out
    assert "small version, not evidence" in out and "paired comparisons" in out
    stored = json.loads((tmp_path / "ablation.json").read_text())
    assert stored["small"] is True and stored["budget"]["seeds"] == 2 and stored["budget"]["steps"] == 2
    assert stored["rows"] == ["none", "M+G+S+I", "none (no noise)", "M+G+S+I (no noise)"]
    for r in stored["rows"]:
        assert sorted(stored["per_seed"][r]) == ["0", "1"]
        for k in ab.METRICS: assert len(stored["summary"][r][k]) == 3
    noise = [(c["on"], c["off"], c["metric"]) for c in stored["paired"] if c["switch"] == "noise"]
    assert sorted(noise) == sorted((r, r + ab.NF, k) for r in ("none", "M+G+S+I") for k in ("LowMotion", "FreezeLate"))
    assert all(c["switch"] == "noise" for c in stored["paired"])        # no switch claim: M+G+S was not run
    assert all(c["verdict"] in ("holds", "opposite", "not resolved") for c in stored["paired"])
    assert (tmp_path / "ablation.png").read_bytes()[:4] == b"\x89PNG"
    assert not any((tmp_path / "runs").glob("*"))                             # run directories removed (no --keep-runs)
    assert stored["command"].startswith("python ") and "--quick" in stored["command"]
    assert res["per_seed"]["none"]["0"]["metrics"]["Freezing"] == stored["per_seed"]["none"]["0"]["metrics"]["Freezing"]
    for r in stored["rows"]:                  # the motion against the data, beside the paper's columns (2 s: 1 seam)
        m = stored["per_seed"][r]["0"]["metrics"]
        assert m["SpeedRatio"] > 0 and 0 <= m["GlitchRate"] <= 1 and m["SeamRatio"] > 0, m
    meta = stored["meta"]                                                    # the one writer's record of the run
    assert meta["fingerprint"] and meta["started"] <= meta["finished"] and "--quick" in meta["command"]
    again = ab.main(["--from-json", str(tmp_path / "ablation.json")])       # statistics recomputed, nothing trained
    assert again["paired"] == stored["paired"] and again["summary"] == stored["summary"]
    meta2 = json.loads((tmp_path / "ablation.json").read_text())["meta"]    # still the measurement's code, not today's
    assert {k: meta2[k] for k in meta} == meta and "--from-json" in meta2["rewritten"]["command"]


def test_label_names_what_is_reduced():
    assert ab.run_label(True, {}) == ab.SMALL
    assert ab.run_label(False, dict(ab.FULL_BUDGET)) == "full budget"
    assert ab.run_label(False, dict(ab.FULL_BUDGET, seeds=2)) == "reduced budget: seeds 2 (full 5)"
    assert ab.run_label(False, dict(ab.FULL_BUDGET, seeds=8)) == "enlarged budget: seeds 8 (full 5)"
    assert ab.run_label(False, dict(ab.FULL_BUDGET, seeds=8, steps=100)).startswith("changed budget: seeds 8 (full 5), steps 100")


def test_no_direction_verdicts():
    assert ab.verdict(-0.1, 0.2, 0) == "no difference resolved"
    assert ab.verdict(0.1, 0.2, 0) == ab.verdict(-0.3, -0.2, 0) == "differs"
    assert ab.verdict(0.1, 0.2, 1) == "holds" and ab.verdict(0.1, 0.2, -1) == "opposite"


def test_bad_set_refused():
    with pytest.raises(SystemExit, match="KEY=VALUE"): ab.parse_set(["lambda_vel"])
