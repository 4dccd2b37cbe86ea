"""Package a trained run as the bundled demo model and write the bundled demo track.

    longdancediff make-toy-data toy_data --n 64 --seconds 30 --seed 0
    longdancediff train --data toy_data --preset demo --out runs/demo --threads 1
    python tools/pack_demo.py runs/demo

writes `longdancediff/assets/demo.pt` (the EMA weights, configuration and normalization statistics; no
optimizer state, so it is a few MB) and `longdancediff/assets/demo.ogg` (a synthesized toy track); `--no-track`
writes the model only.
"""
import argparse
import sys
from pathlib import Path

import torch

from longdancediff.music import write_wav
from longdancediff.toy_music import synth_music
from longdancediff.checkpoints import load_checkpoint, save_checkpoint

ASSETS = Path(__file__).resolve().parents[1] / "longdancediff" / "assets"
TRACK = dict(bpm=110, seconds=20, seed=7, genre="house")   # the demo track: 20 s of toy house at 110 BPM


def pack(run: Path, out: Path = ASSETS / "demo.pt", guidance: float | None = None) -> Path:
    ck = load_checkpoint(run)
    weights = ck["ema"] if ck.get("ema") is not None else ck["model"]
    config = ck["config"] if guidance is None else ck["config"].replace(guidance_weight=guidance)
    state = {"config": config.to_dict(), "step": ck["step"],
             "model": {k: v.detach().clone().float().contiguous() for k, v in weights.items()},
             "ema": None, "mi": None, "optimizer": None, "normalizer": ck["normalizer"].state_dict(),
             "source": f"EMA weights at step {ck['step']} of a run of the {config.preset} preset "
                       f"(seed {config.seed}, attention={config.attention!r})"}
    return save_checkpoint(out, state)


def track(out: Path = ASSETS / "demo.ogg") -> Path:
    audio, sr, _ = synth_music(TRACK["bpm"], TRACK["seconds"], seed=TRACK["seed"], genre=TRACK["genre"])
    return write_wav(out, audio, sr)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run", type=Path, help="a run directory (or checkpoint.pt) from `longdancediff train`")
    ap.add_argument("--guidance", type=float, help="store this sampling guidance weight with the model instead of the "
                    "run's (a sampling setting: training never reads it)")
    ap.add_argument("--no-track", action="store_true", help="leave the demo track (and its cached features) as they are")
    a = ap.parse_args(argv)
    written = [pack(a.run, guidance=a.guidance)] + ([] if a.no_track else [track()])
    for p in written:
        print(f"wrote {p} ({p.stat().st_size / 1e6:.2f} MB)")


if __name__ == "__main__":
    sys.exit(main())
