"The first-window benchmark's paired comparison: per dance, and with the song as the unit."
import numpy as np
import pytest
from script_module import load_script


def rows(silence: list, mirror: list) -> dict:
    "Rows of the benchmark's shape with the given BA values in the opening, constant speed and still elsewhere."
    r = lambda ba: {part: {"speed": [1.0] * len(ba), "still": [0.0] * len(ba), "BA": list(ba)} for part in ("opening", "control")}
    return {"silence": r(silence), "mirror": r(mirror)}


def test_the_difference_is_paired_and_the_song_is_the_unit():
    mod = load_script("benchmarks/experiments/first_window.py")
    # 2 songs x 3 seeds; mirror is 0.1 lower on song 1 and 0.3 lower on song 2, whatever each dance's own level
    s = [0.5, 0.9, 0.1, 0.4, 0.8, 0.6]
    m = [x - 0.1 for x in s[:3]] + [x - 0.3 for x in s[3:]]
    out = mod.paired_differences(rows(s, m), n_songs=2)["opening"]["BA"]
    assert out["mean"] == pytest.approx(-0.2) and out["n"] == 6
    assert out["by_song"] == pytest.approx([-0.1, -0.3])
    assert out["song_lo"] < -0.3 and out["song_hi"] > -0.1            # two songs: a wide interval, wider than per dance
    assert out["hi"] - out["lo"] < out["song_hi"] - out["song_lo"]
    assert mod.paired_differences(rows(s, m), n_songs=2)["opening"]["speed"]["mean"] == 0


def test_dances_without_a_beat_in_the_segment_are_left_out():
    mod = load_script("benchmarks/experiments/first_window.py")
    s, m = [0.5, np.nan, 0.7, 0.2], [0.4, 0.3, 0.6, 0.1]
    out = mod.paired_differences(rows(s, m), n_songs=1)["opening"]["BA"]
    assert out["n"] == 3 and out["mean"] == pytest.approx(-0.1)
    assert "song_lo" not in out                                        # one song: no interval over songs
