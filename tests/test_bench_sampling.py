"""benchmarks/perf/bench_sampling.py's part against the data: a small run end to end (2 songs x 1 seed x 2 s against a toy
dataset of 2 dances), its JSON record, and its options."""
import json

import numpy as np
import pytest
import torch

from script_module import load_script


@pytest.fixture(scope="module")
def bench(): return load_script("benchmarks/perf/bench_sampling.py")


SMALL = ["--data-only", "--songs", "2", "--seeds", "1", "--seconds", "2", "--toy-n", "2", "--toy-seconds", "2", "--threads", "1"]


def test_small_run_prints_and_records_every_measure(bench, tmp_path, capsys):
    threads = torch.get_num_threads()
    try: bench.main(SMALL + ["--out", str(tmp_path / "r.json")])
    finally: torch.set_num_threads(threads)
    out = capsys.readouterr().out
    for label in ("speed ratio", "glitch rate", "seam ratio (seam_blend=0)", "foot-sliding ratio", "freezing share",
                  "Beat Align / truth's", "beat-column control", "FID_k vs the data", "2 song-and-seed pairs"):
        assert label in out, label
    r = json.loads((tmp_path / "r.json").read_text())
    assert r["command"].startswith("python benchmarks/perf/bench_sampling.py --data-only") and r["machine"] and r["date"]
    assert "commit" in r["code"] or "version" in r["code"]
    assert r["meta"]["fingerprint"] and r["meta"]["command"].startswith("python benchmarks/perf/bench_sampling.py --data-only")
    assert r["reference"]["split"] == "all" and r["reference"]["n"] == 2 and r["reference"]["made"]["n"] == 2
    assert r["settings"]["generation"]["seam_blend"] == 20            # the dance command's default: the model's
    pairs = r["results"]["pairs"]
    assert [(p["bpm"], p["seed"]) for p in pairs] == [(95.0, 0), (110.0, 0)]
    for k in ("speed_ratio", "glitch_rate", "seam_ratio", "freezing", "beat_align_ratio"):
        vals = [p[k] for p in pairs]
        m, h, n = r["results"]["summary"][k]
        assert n == 2 and m == pytest.approx(np.mean(vals)), k
        assert h > 0 or vals[0] == vals[1], k                             # a t interval of two numbers
    assert all(p["speed_ratio"] > 0 and 0 <= p["glitch_rate"] <= 1 and p["seam_ratio"] > 0 for p in pairs)


@pytest.mark.filterwarnings("ignore:feature dimensions")          # a reference of one dance twice: constant features
def test_seam_ratio_comes_from_an_unblended_generation(bench):
    from longdancediff.cli import bundled_checkpoint
    from longdancediff.sampling import load_dance_model
    from longdancediff import metrics as M
    dm = load_dance_model(bundled_checkpoint())
    songs = bench.bench_songs(dm.config, 1, 1.5)
    ref = [s["truth"] for s in songs] * 2
    r = bench.against_data(dm, songs, 2, ref, beat_control=False)
    assert r["meta"]["seam_blend"] == dm.config.seam_blend and len(r["pairs"]) == 2
    assert all(p["beat_control_ratio"] is None and p["beat_chance_ratio"] is None for p in r["pairs"])
    assert r["truth"][0]["speed_ratio"] == pytest.approx(1.0)          # the truth against itself
    assert r["FID_k"] is not None and r["truth_FID_k"] is None         # one song: no set of truths


def test_song_bpms_and_options(bench, capsys):
    assert bench.song_bpms(4) == bench.QUALITY_BPMS and bench.song_bpms(2) == bench.QUALITY_BPMS[:2]
    assert len(bench.song_bpms(6)) == 6 and min(bench.song_bpms(6)) == 95 and max(bench.song_bpms(6)) == 140
    for bad in (["--songs", "0"], ["--seconds", "-1"], ["--threads", "x"], ["--data-only", "--no-data"]):
        with pytest.raises(SystemExit) as e: bench.main(bad)
        assert e.value.code == 2, bad
    capsys.readouterr()
