"""benchmarks/experiments/sampler_settings.py: the restated bar, the re-reading of the stored studies, and a tiny study with the
reseed control and the seam and glitch scores (8 dances of 2 s, one or two steps a chunk: seconds)."""
import json
import math

import numpy as np
import pytest
import torch

from script_module import ROOT, load_script

RESULTS = ROOT / "benchmarks" / "results"


@pytest.fixture(scope="module")
def ss(): return load_script("benchmarks/experiments/sampler_settings.py")


def rel(r, lo, hi): return dict(rel=r, rel_lo=lo, rel_hi=hi)


def test_the_restated_bar(ss):
    # per-dance scores: the whole interval inside +-5 %
    assert ss.restated_pass("speed", rel(0.01, -0.04, 0.049))
    assert not ss.restated_pass("speed", rel(0.01, -0.04, 0.051))
    assert not ss.restated_pass("glitch_rate", rel(math.nan, math.nan, math.nan))   # glitches where the baseline had none
    # set scores: no resolved change and the point estimate inside +-5 %, however wide the interval
    assert ss.restated_pass("FID_k", rel(-0.002, -0.103, 0.106))       # DPM-Solver++ 30's kinetic FID: the earlier bar failed it
    assert not ss.old_pass(rel(-0.002, -0.103, 0.106))
    assert not ss.restated_pass("FID_g", rel(-0.0056, -0.0102, -0.0012))   # a small resolved change
    assert not ss.restated_pass("Dist_k", rel(0.06, -0.01, 0.12))       # unresolved, but the point estimate past 5 %
    assert ss.restated_pass("Dist_g", rel(0.0, 0.0, 0.0))


def test_rereading_the_stored_studies(ss, capsys):
    files = sorted(RESULTS.glob("sampler_settings*.json"))
    assert len(files) >= 6
    rd = {f.name: ss.reread(f) for f in files}
    for name, r in rd.items():                                         # planned with the earlier bar, no control, no seams
        assert r["planned_bar"] is None and r["control"] is None, name
        assert all(set(row["lacks"]) == {"glitch_rate", "seam_ratio"} for row in r["rows"].values()), name
    bf16 = rd["sampler_settings_256_bf16.json"]["rows"]["ddim bf16 50"]
    assert bf16["failed"] == ["FID_g"] and bf16["old_bar"]             # passed the earlier bar, fails the restated one
    big = {k: row["failed"] for f in ("sampler_settings_256.json", "sampler_settings_256_r1-2.json",
                                      "sampler_settings_256_dpm30.json") for k, row in rd[f]["rows"].items()}
    assert big == {"ddim bf16 50 r2/4": ["FID_g", "Dist_g"], "ddim bf16 50 r2": ["FID_g"],
                   "ddim bf16 50 r1/2": ["FID_g", "Dist_g"], "dpm++ fp32 30": ["FID_g", "Dist_g"]}   # FID_k passes for all
    assert rd["sampler_settings_64.json"]["rows"]["ddim bf16 50 r2/4"]["passes"]
    assert rd["sampler_settings.json"]["rows"]["ddim bf16 50 r2/4"]["passes"]
    ss.main(["--reread", str(RESULTS / "sampler_settings_256_bf16.json")])
    out = capsys.readouterr().out
    assert "planned with the earlier bar" in out and "fails on FID_g" in out and "lacks glitch_rate, seam_ratio" in out


def test_a_tiny_study_with_the_reseed_control_seams_and_glitches(ss, tmp_path, capsys):
    threads = torch.get_num_threads()
    try:
        ss.main(["--dances", "8", "--seconds", "2", "--baseline", "ddim fp32 1", "--settings", "ddim fp32 2", "--reseed",
                 "--seam-blend", "0", "--boot", "20", "--cache", str(tmp_path / "cache"), "--out", str(tmp_path / "r.json")])
    finally: torch.set_num_threads(threads)
    out = capsys.readouterr().out
    assert "the reseed control" in out and "restated bar" in out and "glitch threshold" in out
    r = json.loads((tmp_path / "r.json").read_text())
    assert r["control"] == "ddim fp32 1 reseeded" and r["control_seeds"] == list(range(ss.RESEED, ss.RESEED + 8))
    assert r["seam_blend"] == 0 and r["bar_rule"] == ss.RESTATED_BAR and r["glitch_threshold"] > 0
    assert "--cache" not in r["command"] and r["meta"]["fingerprint"]
    for k in ("ddim fp32 1", "ddim fp32 2", "ddim fp32 1 reseeded"):
        per = r["per_dance"][k]
        assert set(per) == set(ss.DANCE_METRICS) and all(len(v) == 8 for v in per.values())
        assert all(0 <= g <= 1 for g in per["glitch_rate"]) and all(s > 0 for s in per["seam_ratio"])
    for k in ("ddim fp32 2", "ddim fp32 1 reseeded"):
        c = r["comparison"][k]
        assert set(c["passes_restated"]) == set(ss.DANCE_METRICS + ss.SET_METRICS)
        assert c["passes_restated"] == {m: ss.restated_pass(m, c[m]) for m in c["passes_restated"]}
    # the control is the baseline's setting with other seeds: the same songs, other dances
    shift = np.asarray(r["feature_shift"]["ddim fp32 1 reseeded"]["k"])
    assert (shift > 0).all()
    cached = sorted(p.name for p in (tmp_path / "cache").iterdir())
    assert cached == ["ddim_fp32_1_8x2s_sb0.npz", "ddim_fp32_1_8x2s_seed+1000000_sb0.npz", "ddim_fp32_2_8x2s_sb0.npz"]


def test_run_setting_seeds_and_seams(ss):
    songs = ss.songs(2, 2.0, ss.demo_model().config.feature_set, first=3)
    feats = [s["feats"] for s in songs]
    threads = torch.get_num_threads()
    try:
        a, _, grid = ss.run_setting("ddim fp32 1", feats, 2.0, first=3, seam_blend=0)
        b, _, _ = ss.run_setting("ddim fp32 1", feats, 2.0, first=3, seam_blend=0, seed_offset=ss.RESEED)
        c, _, none = ss.run_setting("ddim fp32 1", feats, 2.0, first=3)          # the model's own blending (20 frames)
    finally: torch.set_num_threads(threads)
    assert grid == (20, grid[1]) and none is None
    assert not np.allclose(a[0], b[0]) and not np.allclose(a[0], c[0])
    m = ss.dance_metrics(a, [s["beats"] for s in songs], 5.0, grid)
    assert set(m) == set(ss.DANCE_METRICS)
    assert "seam_ratio" not in ss.dance_metrics(c, [s["beats"] for s in songs], 5.0, None)


def test_options_are_checked(ss, tmp_path, capsys):
    for bad in (["--reread", str(tmp_path / "none.json")], ["--seam-blend", "x"], ["--settings", "ddim fp64 50"]):
        with pytest.raises(SystemExit) as e: ss.main(bad)
        assert e.value.code == 2, bad
    with pytest.raises(ValueError, match="--seam-blend"):
        ss.main(["--dances", "8", "--seam-blend", "21", "--out", str(tmp_path / "r.json")])
    capsys.readouterr()
