"""The first use of the compiled feature code (librosa's numba functions and the package's own), from several processes
at once on an empty cache: none may crash, then or later.

Each process gets an empty folder for the package's compiled functions (`LONGDANCEDIFF_NUMBA_CACHE`) and numba's own
cache folder is pointed at another empty one (`NUMBA_CACHE_DIR`), so that a package which let numba compile wherever it
likes would have its three processes compile and write the same cache files at the same moment, as they do right after
installing.
"""
import os, subprocess, sys
from pathlib import Path

import numpy as np
import soundfile as sf

CODE = ("import sys\n"
        "from longdancediff.music import music_features\n"
        "print(music_features(sys.argv[1], cache_dir=None).shape)\n")


def _song(path: Path, sr: int, seed: int) -> Path:
    "2 s of a chord with clicks at `sr` (22050 Hz: the resampler runs too)."
    t = np.arange(2 * sr) / sr
    y = sum(0.1 * np.sin(2 * np.pi * f * t) for f in (220 * (1 + 0.1 * seed), 277, 330))
    y = y + 0.01 * np.random.default_rng(seed).standard_normal(len(t))
    for k in range(0, len(y) - 200, int(sr * (0.4 + 0.05 * seed))): y[k:k + 200] += 0.4
    sf.write(path, y.astype(np.float32), sr)
    return path


def test_three_cold_processes_at_once_then_a_fourth(tmp_path):
    ours, numbas = tmp_path / "compiled", tmp_path / "numba-default"
    env = dict(os.environ, LONGDANCEDIFF_NUMBA_CACHE=str(ours), NUMBA_CACHE_DIR=str(numbas), OMP_NUM_THREADS="1",
               PYTHONFAULTHANDLER="1", PYTHONPATH=os.pathsep.join(filter(None, [str(Path(__file__).parent.parent),
                                                                                  os.environ.get("PYTHONPATH")])))
    songs = [_song(tmp_path / f"song{i}.wav", (22050, 30720, 44100)[i], i) for i in range(3)]
    procs = [subprocess.Popen([sys.executable, "-c", CODE, str(s)], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True) for s in songs]
    outs = [p.communicate(timeout=600) for p in procs]
    for p, (out, err) in zip(procs, outs):
        assert p.returncode == 0 and out.strip() == "(120, 438)", f"exit {p.returncode}: {out} {err[-2000:]}"
    fourth = subprocess.run([sys.executable, "-c", CODE, str(songs[0])], env=env, capture_output=True, text=True, timeout=600)
    assert fourth.returncode == 0 and fourth.stdout.strip() == "(120, 438)", f"exit {fourth.returncode}: {fourth.stderr[-2000:]}"
    (folder,) = [d for d in ours.iterdir() if d.is_dir()]
    assert (folder / "ready.json").is_file()
    kept = {p.name for p in folder.rglob("*.nbi")}
    assert any(n.startswith("guf-pitch._pi_wrapper") for n in kept) and any(n.startswith("pitch._pi_wrapper") for n in kept)
    assert any(n.startswith("hpss.") for n in kept), sorted(kept)
    assert not list(numbas.rglob("*.nbi")) if numbas.exists() else True    # nothing went to numba's own folder
