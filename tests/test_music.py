"Tests of longdancediff.music that do not belong in the notebook: file formats, bad input, cache, edge cases."
import json
import math
import os
import re
import shutil
import struct
import subprocess
import sys
import warnings

import numpy as np
from probes import probe
import pytest
import soundfile as sf
import librosa
import torch

from longdancediff import music as M
from longdancediff import hpss as H
from longdancediff.music import (SR, HOP, FPS, FEATURE_SETS, BEAT_COLUMN, load_audio, write_wav, music_features, n_frames,
                                 beat_column, beat_frames, detect_beats, estimate_tempo, tempo_from_beats, music_window,
                                 feature_slices, beat_phase)
from longdancediff.toy_music import GENRES, synth_music, beat_f_measure, tempo_sections


@pytest.fixture(scope="module")
def clip():
    "4 s of synthesized music at SR and its true beats."
    audio, sr, beats = synth_music(110, 4.0, seed=3, genre="rock")
    return audio, beats


def _tone(sr, seconds, channels=1):
    t = np.arange(int(sr * seconds)) / sr
    y = 0.4 * np.sin(2 * np.pi * 330 * t) + 0.2 * np.sin(2 * np.pi * 495 * t)
    return np.stack([y] * channels, 1) if channels > 1 else y


# ---------------------------------------------------------------- loading: formats, rates, channels
@pytest.mark.parametrize("ext,subtype", [("wav", "PCM_16"), ("wav", "FLOAT"), ("flac", "PCM_16"),
                                         ("ogg", "VORBIS"), ("mp3", "MPEG_LAYER_III")])
@pytest.mark.parametrize("sr,channels", [(44100, 2), (22050, 1), (48000, 2)])
def test_load_formats(tmp_path, ext, subtype, sr, channels):
    path = tmp_path / f"x.{ext}"
    sf.write(path, _tone(sr, 1.5, channels), sr, subtype=subtype)
    y, out_sr = load_audio(path)
    assert out_sr == SR and y.dtype == np.float32 and y.ndim == 1
    # lossy codecs add encoder delay/padding: allow a few thousand samples
    tol = 10 if ext in ("wav", "flac") else 4000
    assert abs(len(y) - round(1.5 * SR)) <= tol, len(y)
    # the 330 Hz tone survives: the strongest spectral peak is there
    spec = np.abs(np.fft.rfft(y[: SR]))
    assert abs(np.fft.rfftfreq(SR, 1 / SR)[spec.argmax()] - 330) < 3


def test_load_matches_librosa_load(tmp_path):
    path = tmp_path / "x.flac"
    sf.write(path, _tone(44100, 1.0, 2), 44100)
    ours, _ = load_audio(path)
    ref, _ = librosa.load(path, sr=SR)
    np.testing.assert_array_equal(ours, ref)


def test_lossless_formats_give_identical_features(tmp_path, clip):
    q = np.round(clip[0] * 32767).astype(np.int16)   # the same 16-bit samples in both containers
    sf.write(tmp_path / "a.wav", q, SR); sf.write(tmp_path / "a.flac", q, SR)
    a = music_features(tmp_path / "a.wav", feature_set="toy")
    b = music_features(tmp_path / "a.flac", feature_set="toy")
    np.testing.assert_array_equal(a, b)


@pytest.mark.skipif(shutil.which("ffmpeg") is None, reason="ffmpeg not installed")
def test_load_m4a_through_ffmpeg(tmp_path):
    wav = write_wav(tmp_path / "a.wav", _tone(SR, 1.0).astype(np.float32))
    m4a = tmp_path / "a.m4a"
    subprocess.run(["ffmpeg", "-loglevel", "error", "-y", "-i", str(wav), "-c:a", "aac", str(m4a)], check=True)
    y, sr = load_audio(m4a)
    assert sr == SR and abs(len(y) - SR) < 4000


def test_resampled_length_and_mono_mix(tmp_path):
    left = _tone(24000, 2.0)
    path = tmp_path / "s.wav"
    sf.write(path, np.stack([left, -left], 1), 24000, subtype="FLOAT")  # channels cancel
    y, _ = load_audio(path)
    assert len(y) == round(2.0 * SR) and np.abs(y).max() < 1e-6


# ---------------------------------------------------------------- bad input
def test_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.wav: no such audio file"):
        music_features(tmp_path / "nope.wav")
    with pytest.raises(FileNotFoundError, match="nope.wav"):
        music_features(tmp_path / "nope.wav", cache_dir=tmp_path / "c")


def test_directory_is_not_audio(tmp_path):
    with pytest.raises(IsADirectoryError, match="is a directory"):
        load_audio(tmp_path)


@pytest.mark.parametrize("name", ["notes.wav", "notes.mp3", "notes.txt"])
def test_not_audio(tmp_path, name):
    path = tmp_path / name
    path.write_text("this is not audio\n" * 50)
    with pytest.raises(ValueError, match=f"{name}: not a readable audio file"):
        music_features(path)


def test_empty_file(tmp_path):
    path = tmp_path / "empty.wav"
    sf.write(path, np.zeros(0), SR)
    with pytest.raises(ValueError, match="empty.wav: audio file contains no samples"):
        music_features(path)
    (tmp_path / "zero.wav").write_bytes(b"")
    with pytest.raises(ValueError, match="zero.wav"):
        music_features(tmp_path / "zero.wav")


@pytest.mark.parametrize("feature_set", list(FEATURE_SETS))
def test_silence_warns_and_is_finite(tmp_path, feature_set):
    path = write_wav(tmp_path / "quiet.wav", np.zeros(2 * SR, np.float32))
    with pytest.warns(UserWarning, match="quiet.wav: audio is all silent"):
        F = music_features(path, feature_set=feature_set)
    assert F.shape == (120, FEATURE_SETS[feature_set]) and np.isfinite(F).all()
    assert F[:, beat_column(feature_set)].sum() == 0
    assert detect_beats(np.zeros(2 * SR, np.float32))[1].size == 0


@pytest.mark.parametrize("signal", ["dc", "full_scale_noise", "single_click", "tiny"])
def test_awkward_signals_are_finite(signal):
    rng = np.random.default_rng(0)
    y = {"dc": np.full(SR, 0.5), "full_scale_noise": np.clip(rng.standard_normal(SR), -1, 1),
         "single_click": np.eye(1, SR, SR // 2)[0], "tiny": rng.standard_normal(SR) * 1e-9}[signal].astype(np.float32)
    for fs in FEATURE_SETS:
        F = music_features(y, feature_set=fs)
        assert F.shape == (60, FEATURE_SETS[fs]) and np.isfinite(F).all(), fs


def test_short_clip_against_model_window(tmp_path, clip):
    audio, _ = clip
    path = write_wav(tmp_path / "short.wav", audio[: 2 * SR])
    with pytest.raises(ValueError, match=r"short.wav: clip is 120 frames .* shorter than the 240-frame"):
        music_features(path, min_frames=240)
    assert music_features(path, min_frames=120).shape[0] == 120
    # also when the features come from the cache
    music_features(path, cache_dir=tmp_path / "c")
    with pytest.raises(ValueError, match="short.wav: clip is 120 frames"):
        music_features(path, cache_dir=tmp_path / "c", min_frames=240)


def test_shortest_clip():
    y = np.random.default_rng(1).standard_normal(4 * HOP).astype(np.float32) * 0.1
    for fs in FEATURE_SETS:
        assert music_features(y, feature_set=fs).shape == (4, FEATURE_SETS[fs])
    with pytest.raises(ValueError, match="shorter than the 4-frame"):
        music_features(y[: 3 * HOP])


def test_bad_arrays():
    with pytest.raises(ValueError, match="NaN or inf"):
        music_features(np.full(SR, np.nan, np.float32))
    with pytest.raises(TypeError, match="floating-point"):
        music_features(np.ones(SR, np.int16))
    with pytest.raises(ValueError, match="channels"):
        music_features(np.zeros((20, 20, 20), np.float32))
    with pytest.raises(ValueError, match="unknown feature set"):
        music_features(np.zeros(SR, np.float32), feature_set="mel")


def test_sr_for_files_is_refused(tmp_path, clip):
    path = write_wav(tmp_path / "a.wav", clip[0])
    with pytest.raises(ValueError, match="sr is for arrays"):
        music_features(path, sr=22050)


# ---------------------------------------------------------------- exactness of the fast path
@pytest.mark.parametrize("n", [4 * HOP, 30 * HOP + 7, 31 * HOP, 32 * HOP, 2 * SR + 11])
def test_fast_hpss_is_bit_identical_to_librosa(n):
    y = (np.random.default_rng(n).standard_normal(n) * 0.1).astype(np.float32)
    y[: n // 3] = 0  # exact zeros exercise the soft-mask's zero split
    for ours, ref in zip(H.hpss(y), librosa.effects.hpss(y)):
        np.testing.assert_array_equal(ours, ref)


def _reference_paper(y):
    "The paper set in plain librosa, call for call (its own HPSS, tuning and STFTs): (T + 1, 438) float64."
    mel_db = librosa.power_to_db(librosa.feature.melspectrogram(y=y, sr=SR), ref=np.max)
    mfcc = librosa.feature.mfcc(S=mel_db)
    yh, yp = librosa.effects.hpss(y)
    env = librosa.onset.onset_strength(y=yp, aggregate=np.median, sr=SR)
    _, beats = librosa.beat.beat_track(onset_envelope=env, sr=SR, hop_length=HOP)
    onehot = np.zeros(len(env)); onehot[beats] = 1
    return np.concatenate([mfcc, librosa.feature.delta(mfcc, width=3), librosa.feature.chroma_cqt(y=yh, sr=SR, n_octaves=7),
                           env[None], onehot[None], librosa.feature.tempogram(onset_envelope=env, sr=SR, hop_length=HOP)]).T


def test_paper_features_equal_reference_extraction(clip):
    y = clip[0]
    ref = _reference_paper(y)
    F = music_features(y)
    assert len(ref) == len(F) + 1  # librosa's extra frame centred on the last sample is dropped
    np.testing.assert_array_equal(F, ref[:-1].astype(np.float32))


def _assert_identical(F, ref):
    """'Identical' as the music notebook states it: every feature block within 1e-6 of its own range (max |value|),
    the beat one-hot exactly equal. (On the machines we measured, the difference is exactly 0.)"""
    ref = ref[: len(F)].astype(np.float32)
    assert F.shape == ref.shape
    np.testing.assert_array_equal(F[:, BEAT_COLUMN], ref[:, BEAT_COLUMN])
    for name, sl in feature_slices().items():
        scale = max(float(np.abs(ref[:, sl]).max()), 1e-30)
        assert float(np.abs(F[:, sl].astype(np.float64) - ref[:, sl]).max()) <= 1e-6 * scale, name


def _signal(kind):
    "(audio, its sample rate) for the equality tests: mono or (2, n), 2.5 s."
    rng = np.random.default_rng(5)
    if kind == "clicks":                                  # sharp hits every 0.37 s, off the frame grid
        y = np.zeros(int(2.5 * SR), np.float32); y[(np.arange(0.1, 2.5, 0.37) * SR).astype(int)] = 0.8
        return y, SR
    t = np.arange(int(2.5 * SR)) / SR
    if kind == "chirp":                                   # 60 Hz to 6 kHz, a sweep through every CQT octave
        return (0.5 * np.sin(2 * np.pi * 60 * (100 ** (t / 2.5) - 1) * 2.5 / np.log(100))).astype(np.float32), SR
    if kind == "silence_then_noise":                      # exact zeros (the soft mask's even split), then noise
        y = (0.1 * rng.standard_normal(len(t))).astype(np.float32); y[: SR] = 0
        return y, SR
    if kind == "stereo":                                  # (2, n): two different channels, mixed to mono first
        return np.stack([synth_music(100, 2.5, seed=1)[0], (0.2 * rng.standard_normal(len(t))).astype(np.float32)]), SR
    rate = {"rate_22050": 22050, "rate_11025": 11025, "rate_44100": 44100}[kind]   # resampled to SR first
    tr = np.arange(int(2.5 * rate)) / rate
    return (0.3 * np.sin(2 * np.pi * 220 * tr) * (1 + np.sin(2 * np.pi * 2 * tr)) + 0.05 * rng.standard_normal(len(tr))
            ).astype(np.float32), rate


@pytest.mark.parametrize("workers", [1, 2])
@pytest.mark.parametrize("kind", ["clicks", "chirp", "silence_then_noise", "stereo", "rate_22050", "rate_11025", "rate_44100"])
def test_fast_path_equals_plain_librosa(kind, workers):
    y, rate = _signal(kind)
    F = music_features(y, sr=rate, workers=workers)
    mono = y.mean(axis=0) if y.ndim == 2 else y
    if rate != SR: mono = librosa.resample(mono, orig_sr=rate, target_sr=SR, res_type="soxr_hq")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")                   # librosa's own warnings on the plain path
        ref = _reference_paper(mono.astype(np.float32))
    _assert_identical(F, ref)


def test_silence_equals_plain_librosa():
    with pytest.warns(UserWarning, match="all silent"):
        F = music_features(np.zeros(2 * SR, np.float32), workers=2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        _assert_identical(F, _reference_paper(np.zeros(2 * SR, np.float32)))


def test_a_file_at_an_odd_rate_equals_plain_librosa_load(tmp_path):
    y, rate = _signal("rate_44100")
    sf.write(tmp_path / "odd.wav", y, rate, subtype="FLOAT")
    ref_y, _ = librosa.load(tmp_path / "odd.wav", sr=SR)
    _assert_identical(music_features(tmp_path / "odd.wav"), _reference_paper(ref_y))


def test_fast_tuning_equals_librosa_estimate_tuning():
    rng = np.random.default_rng(2)
    for y in [synth_music(90 + 9 * i, 3, seed=i, genre=GENRES[i % len(GENRES)])[0] for i in range(4)] + \
             [(0.1 * rng.standard_normal(2 * SR)).astype(np.float32), np.zeros(SR, np.float32),
              np.sin(2 * np.pi * 446.0 * np.arange(2 * SR) / SR).astype(np.float32)]:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            assert M._tuning(y) == librosa.estimate_tuning(y=y, sr=SR, bins_per_octave=36)


def test_running_median_equals_scipy_at_awkward_sizes():
    rng = np.random.default_rng(3)
    for shape in [(40, 31), (31, 40), (64, 33), (200, 90)]:
        S = rng.random(shape).astype(np.float32)
        S[:, ::7] = S[:, 3:4]                             # ties
        S[::5] = 0
        for axis in (0, 1):
            np.testing.assert_array_equal(H._running_median(S, 31, axis), H._median_1d(S, 31, axis))


def test_workers_is_checked(clip):
    with pytest.raises(ValueError, match="workers"):
        music_features(clip[0], workers=3)
    with pytest.raises(ValueError, match="workers"):
        music_features(clip[0], workers=0)


# ---------------------------------------------------------------- frames and alignment
@pytest.mark.parametrize("seconds", [0.5, 1.0, 2.37, 3.999, 4.0])
def test_frame_count(seconds):
    y = np.random.default_rng(0).standard_normal(int(round(seconds * SR))).astype(np.float32) * 0.1
    assert music_features(y, feature_set="toy").shape[0] == n_frames(seconds) == int(round(seconds * SR)) // HOP


def test_array_at_other_rate_is_resampled(clip):
    audio, _ = clip
    y22 = librosa.resample(audio, orig_sr=SR, target_sr=22050)
    F = music_features(y22, sr=22050, feature_set="toy")
    assert F.shape[0] == n_frames(len(y22) / 22050)
    assert abs(F.shape[0] - n_frames(4.0)) <= 1


def test_feature_layout():
    sl = feature_slices("paper")
    assert [(k, s.start, s.stop) for k, s in sl.items()] == [
        ("mfcc", 0, 20), ("mfcc_delta", 20, 40), ("chroma_cqt", 40, 52), ("onset", 52, 53), ("beat", 53, 54),
        ("tempogram", 54, 438)]
    assert BEAT_COLUMN == 53 and FEATURE_SETS["paper"] == 438 and FEATURE_SETS["baseline"] == 35


def test_feature_values_have_the_expected_ranges(clip):
    F = music_features(clip[0])
    sl = feature_slices()
    chroma = F[:, sl["chroma_cqt"]]
    assert chroma.min() >= 0 and np.allclose(chroma.max(1), 1, atol=1e-5)  # inf-normalized per frame
    assert set(np.unique(F[:, BEAT_COLUMN])) == {0.0, 1.0}
    assert F[:, sl["onset"]].min() >= 0
    assert np.allclose(F[:, sl["tempogram"]].max(1)[5:-5], 1, atol=1e-5)  # tempogram is max-normalized


def test_baseline_set_matches_edge_style_extraction(clip):
    y = clip[0]
    F = music_features(y, feature_set="baseline")
    env = librosa.onset.onset_strength(y=y, sr=SR)
    mfcc = librosa.feature.mfcc(y=y, sr=SR, n_mfcc=20)
    np.testing.assert_allclose(F[:, 0], env[: len(F)], rtol=1e-6)
    np.testing.assert_allclose(F[:, 1:21], mfcc.T[: len(F)], rtol=1e-5, atol=1e-4)
    peaks = librosa.onset.onset_detect(onset_envelope=env, sr=SR)
    assert set(np.flatnonzero(F[:, 33])) == set(peaks[peaks < len(F)])


def test_toy_set_is_a_subset_of_paper(clip):
    P, T = music_features(clip[0]), music_features(clip[0], feature_set="toy")
    np.testing.assert_array_equal(T[:, 14], P[:, 52])
    np.testing.assert_array_equal(T[:, :14], P[:, :14])
    # the toy beat column is the local-tempo tracker's (the paper's column 53 is the global one's)
    np.testing.assert_array_equal(beat_frames(T, "toy"), np.round(detect_beats(clip[0], varying=True)[1] * FPS).astype(int))


def test_toy_phase_set_extends_toy_with_the_phase_of_its_beats(clip):
    T, P = music_features(clip[0], feature_set="toy"), music_features(clip[0], feature_set="toy_phase")
    np.testing.assert_array_equal(P[:, :16], T)
    sl = feature_slices("toy_phase")["beat_phase"]
    assert beat_column("toy_phase") == beat_column("toy") == 15 and (sl.start, sl.stop) == (16, 18)
    np.testing.assert_allclose(np.hypot(P[:, 16], P[:, 17]), 1.0, atol=1e-5)      # a point on the circle every frame
    beats = beat_frames(P, "toy_phase")
    np.testing.assert_allclose(P[beats, 16:18], np.tile([0.0, 1.0], (len(beats), 1)), atol=1e-4)


def test_beat_phase_between_and_beyond_beats():
    onehot = np.zeros(200, np.float32); onehot[[40, 80, 130]] = 1           # periods 40 and 50: median 45
    ph = np.arctan2(*beat_phase(onehot)) / (2 * np.pi) % 1.0
    np.testing.assert_allclose(ph[[60, 105]], [0.5, 0.5], atol=1e-6)         # halfway through each beat
    np.testing.assert_allclose(ph[40 - 9], 1 - 9 / 45, atol=1e-6)            # before the first beat: median period
    np.testing.assert_allclose(ph[130 + 9], 9 / 45, atol=1e-6)               # after the last one too
    for few in (np.zeros(50), np.eye(1, 50, 10)[0]):                        # no period: no phase
        np.testing.assert_array_equal(beat_phase(few), np.zeros((2, 50), np.float32))


# ---------------------------------------------------------------- cache
def test_cache_hit_does_not_recompute(tmp_path, clip, monkeypatch):
    path = write_wav(tmp_path / "a.wav", clip[0])
    F = music_features(path, cache_dir=tmp_path / "c", feature_set="toy")
    def boom(*a, **k): raise AssertionError("recomputed")
    monkeypatch.setattr(M, "_extract", boom)
    np.testing.assert_array_equal(music_features(path, cache_dir=tmp_path / "c", feature_set="toy"), F)
    with pytest.raises(AssertionError, match="recomputed"):  # another setting is another entry
        music_features(path, cache_dir=tmp_path / "c", feature_set="baseline")


def test_cache_invalidated_by_content_and_settings(tmp_path, clip, monkeypatch):
    audio = clip[0]
    path = tmp_path / "a.wav"
    write_wav(path, audio)
    a = music_features(path, cache_dir=tmp_path / "c", feature_set="toy")
    write_wav(path, audio[::-1].copy())                  # same name and length, new content
    b = music_features(path, cache_dir=tmp_path / "c", feature_set="toy")
    assert not np.array_equal(a, b)
    np.testing.assert_array_equal(b, music_features(path, feature_set="toy"))
    monkeypatch.setattr(M, "FEATURE_VERSION", M.FEATURE_VERSION + 1)
    n_before = len(list((tmp_path / "c").glob("*.npy")))
    music_features(path, cache_dir=tmp_path / "c", feature_set="toy")
    assert len(list((tmp_path / "c").glob("*.npy"))) == n_before + 1


def test_cache_for_arrays_and_rates(tmp_path, clip):
    audio = clip[0][: 2 * SR]
    k1 = M._key(audio, None, "toy")
    assert k1 == M._key(audio.copy(), SR, "toy")
    assert k1 != M._key(audio, 22050, "toy")
    assert k1 != M._key(audio * 0.5, None, "toy")
    F = music_features(audio, cache_dir=tmp_path, feature_set="toy")
    np.testing.assert_array_equal(music_features(audio, cache_dir=tmp_path, feature_set="toy"), F)


def test_cache_list_reads_in_order_and_writes_the_first(tmp_path, clip, monkeypatch):
    path = write_wav(tmp_path / "a.wav", clip[0])
    F = music_features(path, cache_dir=tmp_path / "b", feature_set="toy")
    monkeypatch.setattr(M, "_extract", lambda *a, **k: pytest.fail("recomputed"))
    np.testing.assert_array_equal(music_features(path, cache_dir=[tmp_path / "a", tmp_path / "b"], feature_set="toy"), F)
    assert not (tmp_path / "a").exists()                     # a hit in a later directory writes nothing
    monkeypatch.undo()
    music_features(path, cache_dir=[tmp_path / "a", tmp_path / "c"], feature_set="toy")
    assert len(list((tmp_path / "a").glob("toy-*.npy"))) == 1 and not (tmp_path / "c").exists()
    for bad in (3, [tmp_path, 3], {"a": 1}):
        with pytest.raises(TypeError, match="cache_dir: expected a directory"): music_features(path, cache_dir=bad)


def test_unwritable_cache_warns_and_returns_the_features(tmp_path, clip):
    path = write_wav(tmp_path / "a.wav", clip[0])
    (tmp_path / "f").write_text("a file, not a directory")
    with pytest.warns(UserWarning, match="could not cache the music features"):
        F = music_features(path, cache_dir=tmp_path / "f" / "c", feature_set="toy")
    np.testing.assert_array_equal(F, music_features(path, feature_set="toy"))


def test_user_cache_dir(monkeypatch, tmp_path):
    monkeypatch.setenv("LONGDANCEDIFF_CACHE", str(tmp_path / "x"))
    assert M.user_cache_dir() == tmp_path / "x"
    monkeypatch.delenv("LONGDANCEDIFF_CACHE"); monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert M.user_cache_dir() == tmp_path / "longdancediff" / "features"


def test_importing_music_loads_neither_numba_nor_the_separation():
    "A dance whose features are cached never pays for numba or librosa's feature modules."
    code = "import sys, longdancediff.music\nprint(sorted(m for m in ('numba', 'longdancediff.hpss', 'librosa.core.pitch', 'librosa.feature') if m in sys.modules))"
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "[]"


def test_corrupt_cache_is_recomputed(tmp_path, clip):
    path = write_wav(tmp_path / "a.wav", clip[0][: 2 * SR])
    F = music_features(path, cache_dir=tmp_path / "c", feature_set="toy")
    (entry,) = (tmp_path / "c").glob("*.npy")
    entry.write_bytes(entry.read_bytes()[:100])
    np.testing.assert_array_equal(music_features(path, cache_dir=tmp_path / "c", feature_set="toy"), F)
    assert not [p for p in (tmp_path / "c").iterdir() if p.name.endswith(".tmp")]


# ---------------------------------------------------------------- beats and tempo
def test_detect_beats_matches_feature_column(clip):
    F = music_features(clip[0])
    _, times = detect_beats(clip[0])
    np.testing.assert_array_equal(np.round(times * FPS).astype(int), beat_frames(F))


def test_local_tempo_tracker_follows_tempo_changes():
    "A piece whose tempo moves by up to 20 %: the global tracker slips, the local one (the toy sets') keeps up."
    audio, _, truth = synth_music(130, 30, seed=43, genre="jazz", tempo_spread=0.2)
    assert np.ptp(60 / np.diff(truth)) > 20                                  # the tempo really moves (BPM)
    f_global, f_local = (beat_f_measure(truth, detect_beats(audio, varying=v)[1]) for v in (False, True))
    assert f_local >= 0.97 and f_local > f_global
    T = music_features(audio, feature_set="toy")
    assert beat_f_measure(truth, beat_frames(T, "toy") / FPS) == f_local
    steady, _, st = synth_music(96, 10.0, seed=5, genre="rock")             # and it does no harm at one tempo
    assert beat_f_measure(st, detect_beats(steady, varying=True)[1]) >= 0.9


@pytest.mark.parametrize("genre", GENRES)
def test_detected_tempo_per_genre(genre):
    audio, _, truth = synth_music(96, 10.0, seed=5, genre=genre)
    bpm, beats = detect_beats(audio)
    assert abs(bpm / 96 - 1) < 0.02
    assert beat_f_measure(truth, beats) >= 0.8
    assert estimate_tempo(audio) == bpm


def test_tempo_from_beats_is_robust_to_missing_and_jittered_beats():
    rng = np.random.default_rng(0)
    t = 0.3 + np.arange(40) * 60 / 133 + rng.normal(0, 0.008, 40)
    assert abs(tempo_from_beats(np.delete(t, [3, 17, 18, 30])) - 133) < 0.5
    assert tempo_from_beats([]) == 0.0
    # 3 minutes of beats rounded to 60-fps frames: no drift in the beat count, no tilt from a bad last beat
    q = np.round((0.2 + np.arange(354) * 60 / 118.3) * FPS) / FPS
    assert abs(tempo_from_beats(q) - 118.3) < 0.05
    assert abs(tempo_from_beats(np.r_[q[:-1], q[-1] - 0.3]) - 118.3) < 0.05


def test_beat_frames_checks_shape():
    with pytest.raises(ValueError, match="expected"):
        beat_frames(np.zeros((10, 35)))
    F = np.zeros((10, 35)); F[[2, 7], 34] = 1
    np.testing.assert_array_equal(beat_frames(F, "baseline"), [2, 7])


def test_beat_f_measure_agrees_with_mir_eval():
    mir_eval = pytest.importorskip("mir_eval")
    rng = np.random.default_rng(0)
    for _ in range(30):
        ref = np.sort(rng.uniform(0, 30, rng.integers(5, 60)))
        est = np.sort(np.concatenate([ref[rng.random(len(ref)) < 0.8] + rng.normal(0, 0.05, 1),
                                      rng.uniform(0, 30, rng.integers(0, 10))]))
        expect = mir_eval.beat.f_measure(mir_eval.beat.trim_beats(ref), mir_eval.beat.trim_beats(est), 0.07)
        assert beat_f_measure(ref, est) == pytest.approx(expect)


# ---------------------------------------------------------------- music_window
def test_music_window_padding_policy():
    F = np.arange(50, dtype=np.float32).reshape(10, 5) + 1
    np.testing.assert_array_equal(music_window(F, 2, 3), F[2:5])
    w = music_window(F, 8, 5)
    np.testing.assert_array_equal(w[:2], F[8:]); assert not w[2:].any()
    w = music_window(F, -3, 5)
    assert not w[:3].any(); np.testing.assert_array_equal(w[3:], F[:2])
    assert not music_window(F, 20, 4).any() and music_window(F, 20, 4).shape == (4, 5)
    with pytest.raises(ValueError, match="outside the clip"):
        music_window(F, 8, 5, pad="error")
    with pytest.raises(ValueError, match="pad must be"):
        music_window(F, 0, 5, pad="edge")
    w = music_window(F, 0, 3); w[:] = 0
    assert F[0, 0] == 1  # a copy, not a view


# ---------------------------------------------------------------- synthesizer and writing
def test_synth_music_contract():
    for bpm in (80, 135):
        audio, sr, beats = synth_music(bpm, 7.5, seed=2)
        assert audio.dtype == np.float32 and audio.shape == (int(7.5 * SR),) and sr == SR
        assert np.isfinite(audio).all() and 0.5 < np.abs(audio).max() <= 0.9 + 1e-6
        assert beats[0] >= 0 and beats[-1] < 7.5 and beats[0] < 60 / bpm
        np.testing.assert_allclose(np.diff(beats), 60 / bpm)
        assert len(beats) == int(np.floor((7.5 - beats[0]) * bpm / 60)) + 1


def test_synth_music_seeds_genres_and_rates():
    a = synth_music(100, 3, seed=1, genre="jazz")[0]
    assert np.array_equal(a, synth_music(100, 3, seed=1, genre="jazz")[0])
    assert not np.array_equal(a, synth_music(100, 3, seed=2, genre="jazz")[0])
    assert not np.array_equal(a, synth_music(100, 3, seed=1, genre="house")[0])
    audio, sr, _ = synth_music(100, 2, seed=1, sr=22050)
    assert sr == 22050 and len(audio) == 44100
    with pytest.raises(ValueError, match="bpm"):
        synth_music(10, 3)
    with pytest.raises(ValueError, match="unknown genre"):
        synth_music(100, 3, genre="polka")


def test_tempo_changes_fall_on_bar_lines_within_the_spread():
    for spread, bars in ((0.15, (2, 4)), (0.3, (1, 1))):
        audio, sr, beats = synth_music(100, 40, seed=4, tempo_spread=spread, section_bars=bars)
        assert audio.shape == (40 * SR,) and beats[0] >= 0 and beats[-1] < 40
        bpm = 60 / np.diff(beats)
        assert np.all(np.abs(bpm / 100 - 1) <= spread + 1e-9)
        np.testing.assert_allclose(bpm[:4 * bars[0]], 100)                   # the first section at the given tempo
        starts = np.r_[0, np.flatnonzero(np.abs(np.diff(bpm)) > 1e-6) + 1]    # first beat of each section
        assert len(starts) >= 5 and np.all(starts % 4 == 0)
        gaps = np.diff(starts) // 4
        assert gaps.min() >= bars[0] and gaps.max() <= bars[1]
        for a, b in zip(starts, np.r_[starts[1:], len(bpm)]):                 # steady inside a section
            np.testing.assert_allclose(bpm[a:b], bpm[a])
    lengths = np.diff(tempo_sections(100, 120, 0.1, 0.0, seed=9, bars=(1, 2), jump=0.5)) * 100 / 60
    odd = np.flatnonzero(np.abs(lengths - 1) > 1e-6)                          # jumps: held or cut-short beats
    np.testing.assert_allclose(np.unique(np.round(lengths, 6)), [0.5, 1.0, 1.5])
    assert np.all(odd % 4 == 3) and 10 <= len(odd)                            # a bar's last beat, at about 2/3 of the changes
    a1, _, b1 = synth_music(100, 6, seed=4, tempo_spread=0.15)
    a2, _, b2 = synth_music(100, 6, seed=4, tempo_spread=0.15)
    assert np.array_equal(a1, a2) and np.array_equal(b1, b2)                  # seeded
    assert np.array_equal(synth_music(100, 6, seed=4)[0], synth_music(100, 6, seed=4, tempo_spread=0.0)[0])
    for bad, match in ((dict(tempo_spread=1.0), "tempo_spread"), (dict(tempo_spread=-0.1), "tempo_spread"),
                       (dict(tempo_jump=1.0), "tempo_jump"),
                       (dict(bpm=220, tempo_spread=0.2), r"leaves \[40, 240\]")):
        with pytest.raises(ValueError, match=match):
            synth_music(**{"bpm": 100, "seconds": 3, **bad})
    with pytest.raises(ValueError, match="section bars"):
        tempo_sections(100, 10, 0.0, 0.1, bars=(0, 2))
    t = tempo_sections(120, 10, 0.25, 0.0, bars=(1, 1))                       # no spread: a steady grid from t0
    np.testing.assert_allclose(t, 0.25 + 0.5 * np.arange(len(t)))
    assert t[-1] >= 10 - 0.5


def test_genres_sound_different():
    "Mean MFCCs separate the timbres better than the seed does."
    means = {g: [music_features(synth_music(110, 4, seed=s, genre=g)[0], feature_set="toy")[:, 1:14].mean(0)
                 for s in (1, 2)] for g in GENRES}
    within = np.mean([np.linalg.norm(a - b) for a, b in means.values()])
    between = np.mean([np.linalg.norm(means[g][0] - means[h][0]) for g in GENRES for h in GENRES if g < h])
    assert between > 2 * within


def test_write_wav_atomic_and_checked(tmp_path):
    y = synth_music(100, 1, seed=0)[0]
    p = write_wav(tmp_path / "sub" / "a.wav", y)
    assert p.exists() and sf.info(p).samplerate == SR
    with pytest.raises(ValueError, match="exceed"):
        write_wav(tmp_path / "b.wav", y * 2)
    with pytest.raises(ValueError, match="mono"):
        write_wav(tmp_path / "b.wav", np.stack([y, y]))
    with pytest.raises(ValueError, match="b.unknownext: cannot write audio"):
        write_wav(tmp_path / "b.unknownext", y)
    with pytest.raises(FileExistsError, match="a.wav: already exists"):
        write_wav(p, y, overwrite=False)
    assert sorted(x.name for x in tmp_path.iterdir()) == ["sub"]  # nothing half-written left behind



# ---------------------------------------------------------------- hostile files: headers, truncation, limits
def _wav_bytes(rate=44100, ch=1, data=b"\0" * 1000, declared=None):
    "A PCM-16 WAV whose header may declare more data than it holds."
    n = len(data) if declared is None else declared
    fmt = struct.pack("<HHIIHH", 1, ch, rate, (rate * ch * 2) % 2**32, (2 * ch) % 2**16, 16)
    return (b"RIFF" + struct.pack("<I", (36 + n) % 2**32) + b"WAVE" + b"fmt " + struct.pack("<I", 16) + fmt
            + b"data" + struct.pack("<I", n % 2**32) + data)


def _flac_declaring(tmp_path, name, total_samples):
    "A real 1000-sample FLAC whose STREAMINFO claims `total_samples`."
    sf.write(tmp_path / "small.flac", np.zeros(1000, np.float32), 44100)
    b = bytearray((tmp_path / "small.flac").read_bytes())
    v = int.from_bytes(b[18:26], "big")
    b[18:26] = ((v & ~((1 << 36) - 1)) | total_samples).to_bytes(8, "big")
    (tmp_path / name).write_bytes(b)
    return tmp_path / name


def _probe(paths):
    "music_features on each path in a fresh process: {path: [seconds, peak RSS growth in MB, [type, message]]}."
    return probe("longdancediff.music.music_features", paths)


def test_crafted_audio_headers_fail_fast_with_little_memory(tmp_path):
    whole = tmp_path / "whole.wav"
    sf.write(whole, 0.1 * np.sin(np.arange(SR) / 10), SR, subtype="PCM_16")
    cases = {
        "rate.wav": (_wav_bytes(rate=2_000_000_000), "the header declares a sample rate of 2000000000 Hz"),
        "slow.wav": (_wav_bytes(rate=10), "the header declares a sample rate of 10 Hz"),
        "channels.wav": (_wav_bytes(ch=1000), "the header declares 1000 channels"),
        "half.wav": (whole.read_bytes()[:SR + 44], f"truncated: the header declares {SR} frames ({SR / SR:.2f} s), the file holds {SR // 2}"),
    }
    for name, (blob, _) in cases.items(): (tmp_path / name).write_bytes(blob)
    _flac_declaring(tmp_path, "ages.flac", (1 << 36) - 1)
    cases["ages.flac"] = (None, "the header declares 433 hours of audio, over the limit of 3 hours")
    _flac_declaring(tmp_path, "short.flac", 2 * 3600 * 44100)
    cases["short.flac"] = (None, f"truncated: the header declares {2 * 3600 * 44100} frames")
    res = _probe([tmp_path / n for n in cases])
    for name, (_, msg) in cases.items():
        secs, mb, err = res[str(tmp_path / name)]
        assert err is not None and err[0] == "ValueError", (name, err)
        assert err[1].startswith(str(tmp_path / name) + ": ") and msg in err[1], (name, err[1])
        assert secs < 10 and mb < 300, (name, secs, mb)


def test_streamed_wav_without_a_size_is_read(tmp_path):
    "ffmpeg writing to a pipe leaves the data size at 0xFFFFFFFF: not truncation, just unknown."
    data = (np.sin(np.arange(4 * HOP * 10) / 7) * 8000).astype("<i2").tobytes()
    (tmp_path / "pipe.wav").write_bytes(_wav_bytes(rate=SR, data=data, declared=0xFFFFFFFF))
    y, _ = load_audio(tmp_path / "pipe.wav")
    assert len(y) == 4 * HOP * 10


def test_absurd_arguments_are_refused(tmp_path):
    path = write_wav(tmp_path / "a.wav", np.zeros(SR, np.float32))
    for kw, msg in [(dict(sr=0), "sr must be an integer in [1000, 384000]"), (dict(sr=float("nan")), "sr must be"),
                    (dict(offset=-1), "offset must be a finite number"), (dict(offset=float("inf")), "offset must be"),
                    (dict(duration=0), "duration must be a finite number in (0, 10800]"),
                    (dict(duration=float("nan")), "duration must be"), (dict(offset=2.0), "a.wav: offset 2 s is at or past the end")]:
        with pytest.raises(ValueError, match=re.escape(msg)):
            load_audio(path, **kw)
    with pytest.raises(ValueError, match="min_frames must be an integer"):
        music_features(path, min_frames=float("inf"))


# ---------------------------------------------------------------- spans
@pytest.mark.parametrize("rate", [SR, 44100, 22050, 48000])
def test_a_span_equals_the_same_samples_of_the_whole_file(tmp_path, rate):
    t = np.arange(6 * rate) / rate
    path = tmp_path / "x.wav"
    sf.write(path, 0.4 * np.sin(2 * np.pi * 330 * t) * np.sin(2 * np.pi * 0.5 * t), rate, subtype="FLOAT")
    whole, _ = load_audio(path)
    part, _ = load_audio(path, offset=1.37, duration=2.5)
    k = round(1.37 * SR)
    assert len(part) == round(2.5 * SR)
    np.testing.assert_allclose(part, whole[k:k + len(part)], atol=1e-5)
    tail, _ = load_audio(path, offset=5.0, duration=3.0)                 # runs past the end: what there is
    np.testing.assert_allclose(tail, whole[5 * SR:], atol=1e-5)


def test_a_span_reads_only_its_frames_from_disk(tmp_path, monkeypatch):
    path = tmp_path / "long.wav"
    sf.write(path, np.zeros(60 * 44100, np.float32), 44100, subtype="PCM_16")
    read = []
    class Counting(sf.SoundFile):
        def read(self, frames=-1, *a, **k):
            out = super().read(frames, *a, **k); read.append(len(out)); return out
    monkeypatch.setattr(M.sf, "SoundFile", Counting)
    y, _ = load_audio(path, offset=30.0, duration=2.0)
    assert len(y) == 2 * SR
    assert sum(read) <= 2.2 * 44100 + 1, sum(read)                       # 2 s and 0.1 s on each side, of 60 s


def test_span_features_match_the_full_analysis(tmp_path):
    audio, _, _ = synth_music(105, 14, seed=5, genre="house")
    path = write_wav(tmp_path / "song.wav", audio)
    full = music_features(path, feature_set="toy")
    span = music_features(path, feature_set="toy", offset=6.0, duration=3.0)
    assert span.shape == (180, FEATURE_SETS["toy"])
    rows = slice(360, 540)
    np.testing.assert_allclose(span[:, 1:14], full[rows, 1:14], atol=1e-3)   # MFCC 1-13: unchanged
    c0 = span[:, 0] - full[rows, 0]
    np.testing.assert_allclose(c0, c0.mean(), atol=1e-3)                    # MFCC 0: a constant shift at most
    onset = full[rows, 14]
    assert np.abs(span[:, 14] - onset).max() < 0.1 * onset.max()
    start = music_features(path, feature_set="toy", duration=3.0)            # a span from the start
    np.testing.assert_allclose(start[:, 1:14], full[:180, 1:14], atol=1e-3)
    with pytest.raises(ValueError, match="song.wav: offset 20 s is at or past the end"):
        music_features(path, offset=20.0, duration=1.0)
    with pytest.raises(ValueError, match="shorter than the 240-frame"):
        music_features(path, feature_set="toy", duration=3.0, min_frames=240)
    arr = music_features(load_audio(path)[0], feature_set="toy", offset=6.0, duration=3.0)  # arrays take spans too
    np.testing.assert_allclose(arr, span, atol=1e-3)


def test_spans_have_their_own_cache_entries(tmp_path, clip):
    path = write_wav(tmp_path / "a.wav", clip[0])
    cache = tmp_path / "c"
    a = music_features(path, feature_set="toy", cache_dir=cache)
    b = music_features(path, feature_set="toy", cache_dir=cache, offset=1.0, duration=1.0)
    assert len(list(cache.glob("*.npy"))) == 2 and b.shape == (60, 16)
    np.testing.assert_array_equal(music_features(path, feature_set="toy", cache_dir=cache, offset=1.0, duration=1.0), b)
    assert a.shape[0] == 240


# ---------------------------------------------------------------- arrays of any kind
def test_any_float_array_or_tensor_is_accepted(clip):
    y = clip[0][: 2 * SR]
    ref = music_features(y, feature_set="toy")
    for x in (y.astype(np.float64), torch.from_numpy(y), torch.from_numpy(y).double(), y.tolist()):
        np.testing.assert_allclose(music_features(x, feature_set="toy"), ref, atol=1e-4)
    half = music_features(y.astype(np.float16), feature_set="toy")
    assert half.shape == ref.shape and np.isfinite(half).all()
    assert np.isfinite(music_features(torch.from_numpy(y).bfloat16(), feature_set="toy")).all()


@pytest.mark.parametrize("bad", [np.ones(SR, np.int16), np.ones(SR, np.int32), np.ones(SR, bool), np.ones(SR, np.complex64),
                                 np.array(["a"] * SR), np.array([None] * SR), torch.ones(SR, dtype=torch.int16), None, {"a": 1}])
def test_integers_and_garbage_are_a_type_error(bad):
    with pytest.raises(TypeError, match="expected floating-point samples in \\[-1, 1\\]"):
        music_features(bad)


@pytest.mark.parametrize("bad,msg", [(np.full(SR, np.inf, np.float32), "NaN or inf"),
                                     (np.full(SR, 1e30, np.float32), "samples reach 1e\\+30"),
                                     (np.zeros((3, 3, SR), np.float32), "channels")])
def test_bad_sample_values_are_a_value_error(bad, msg):
    with pytest.raises(ValueError, match=msg):
        music_features(bad)
    with pytest.raises(ValueError, match="sr must be an integer"):
        music_features(np.zeros(SR, np.float32), sr=float("inf"))


@pytest.mark.parametrize("frames", [4, 5, 9])
def test_never_nan_for_finite_input(frames):
    rng = np.random.default_rng(frames)
    n = frames * HOP + 17
    signals = {"silence": np.zeros(n), "dc": np.full(n, -0.8), "noise": rng.uniform(-1, 1, n), "tiny": rng.standard_normal(n) * 1e-30,
               "loud": rng.uniform(-1, 1, n) * 1e4, "nyquist": np.resize([1.0, -1.0], n)}
    for name, y in signals.items():
        for fs in FEATURE_SETS:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                F = music_features(y.astype(np.float32), feature_set=fs)
            assert F.shape == (frames, FEATURE_SETS[fs]) and np.isfinite(F).all(), (name, fs)


def test_a_crafted_cache_file_is_recomputed_not_loaded(tmp_path, clip):
    path = write_wav(tmp_path / "a.wav", clip[0][: 2 * SR])
    F = music_features(path, cache_dir=tmp_path / "c", feature_set="toy")
    (entry,) = (tmp_path / "c").glob("*.npy")
    header = {"descr": "<f4", "fortran_order": False, "shape": (10**9, 16)}    # 64 GB declared, 128 bytes held
    with open(entry, "wb") as fh: np.lib.format.write_array_header_1_0(fh, header)
    np.testing.assert_array_equal(music_features(path, cache_dir=tmp_path / "c", feature_set="toy"), F)
    np.testing.assert_array_equal(np.load(entry), F)                          # and the entry was rewritten
