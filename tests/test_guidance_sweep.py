"The guidance sweep: its beat lag (how late the body's pauses come after the music's beats), its arguments and its store of runs."
import argparse

import numpy as np
import pytest
from script_module import load_script



def sweep(): return load_script("benchmarks/experiments/guidance_sweep.py")


def pausing_dance(lag: float, period: int = 36, n: int = 1200) -> np.ndarray:
    "(n, 24, 3) joints that all move along x with speed 1 - cos(2 pi (t - lag) / period): a pause `lag` frames after each beat."
    t = np.arange(n, dtype=float)
    x = np.cumsum(1 - np.cos(2 * np.pi * (t - lag) / period)) / 60
    j = np.zeros((n, 24, 3)); j[:, :, 0] = x[:, None]; j[:, :, 1] = np.linspace(0, 1, 24)[None]
    return j


@pytest.mark.parametrize("lag", [0, 6, -5, 11])
def test_beat_lag_reads_the_offset_of_the_pauses(lag):
    mod = sweep()
    beats = np.arange(0, 1200, 36)
    assert abs(mod.beat_lag(pausing_dance(lag), beats) - lag) <= 1


def test_beat_lag_of_a_dance_that_never_pauses_is_nan():
    mod = sweep()
    j = np.zeros((600, 24, 3)); j[:, :, 0] = np.arange(600)[:, None] / 60     # constant speed: no minimum
    assert np.isnan(mod.beat_lag(j, np.arange(0, 600, 30)))


def test_per_dance_scores_a_late_dance_lower_on_beat_align():
    mod = sweep()
    beats = np.arange(0, 1200, 36)
    on, late = mod.per_dance(pausing_dance(0), beats), mod.per_dance(pausing_dance(9), beats)
    assert on["BeatAlign"] > 0.9 and late["BeatAlign"] < 0.2
    assert on["speed"] == pytest.approx(late["speed"], rel=0.02)


def test_model_arguments(tmp_path):
    mod = sweep()
    assert mod.parse_model("bundled") == ("bundled", None)
    ck = tmp_path / "checkpoint.pt"; ck.write_bytes(b"")
    assert mod.parse_model(f"mine={ck}") == ("mine", str(ck))
    for bad in ("mine", f"={ck}", "mine=", f"mine={tmp_path / 'missing.pt'}"):
        with pytest.raises(argparse.ArgumentTypeError): mod.parse_model(bad)


def test_a_stored_run_is_reused_only_for_the_same_task(tmp_path):
    mod = sweep()
    ck = tmp_path / "model.pt"; ck.write_bytes(b"weights")
    task = dict(label="m", checkpoint=str(ck), w=2.5, pieces={"val": [["a", "a.wav", "a.pkl"]]}, seeds=[0], seconds=4.0,
                threads=1)
    r = dict(label="m", w=2.5, rows=[dict(split="val", name="a", seed=0, BeatAlign=0.5)], wall_s=3.0,
             test_joints=[np.ones((240, 24, 3))])
    cache = tmp_path / "cache"
    assert mod.load_cached(cache, task) is None
    mod.store(cache, task, r)
    assert [p.name for p in cache.iterdir()] == ["m_w2.5.npz"]        # no temporary file left behind
    back = mod.load_cached(cache, task)
    assert back["rows"] == r["rows"] and back["wall_s"] == 3.0
    np.testing.assert_array_equal(back["test_joints"][0], r["test_joints"][0])
    assert mod.load_cached(cache, dict(task, seconds=8.0)) is None     # another length
    assert mod.load_cached(cache, dict(task, seeds=[0, 1])) is None    # other seeds
    ck.write_bytes(b"retrained weights")                             # the checkpoint changed on disk
    assert mod.load_cached(cache, task) is None
    assert mod.load_cached(None, task) is None


def test_groups_compare_model_means_and_distances_from_the_data():
    mod = sweep()
    means = {lab: dict(BeatAlign=ba, beat_lag=lag, speed=sp, FootSliding=1.0, PFC=1.0)
             for lab, ba, lag, sp in [("a", 0.6, 3.0, 0.5), ("b", 0.7, -3.0, 0.7), ("c", 0.8, 1.0, 0.3), ("d", 0.9, -1.0, 0.1)]}
    data = dict(BeatAlign=0.75, beat_lag=0.0, speed=0.2, FootSliding=0.5, PFC=0.5)
    g = mod.compare_groups(means, data, [("x", ["a", "b"]), ("y", ["c", "d"])])
    assert g["BeatAlign"]["diff"] == pytest.approx(0.2) and g["BeatAlign"]["half"] > 0
    assert g["beat_lag"]["x"] == [3.0, 3.0] and g["beat_lag"]["diff"] == pytest.approx(-2.0)    # closer to the data: negative
    assert g["speed"]["y"] == pytest.approx([0.1, 0.1]) and g["speed"]["diff"] == pytest.approx(-0.3)
    assert g["FootSliding"]["diff"] == 0.0 and g["FootSliding"]["half"] == 0.0


def test_welch_interval_matches_scipy():
    mod = sweep()
    from scipy import stats
    a, b = [0.61, 0.73, 0.66], [0.73, 0.66, 0.70, 0.52]
    d, h, df = mod.welch(a, b)
    r = stats.ttest_ind(b, a, equal_var=False)
    lo, hi = r.confidence_interval(0.95)
    assert d == pytest.approx((lo + hi) / 2) and h == pytest.approx((hi - lo) / 2) and df == pytest.approx(r.df)


def test_group_arguments():
    mod = sweep()
    assert mod.parse_group("full=a,b,c") == ("full", ["a", "b", "c"])
    for bad in ("full", "full=a", "=a,b"):
        with pytest.raises(argparse.ArgumentTypeError): mod.parse_group(bad)
