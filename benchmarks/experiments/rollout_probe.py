#!/usr/bin/env python
"""Inside the chunks of a model's own rollout: does the body still move between the seams, and does it move after a
real past at the same point of the song?

For each checkpoint, dances to synthesized songs (`bench_sampling.bench_songs`, the songs of `motion_sweep.py`) with
seam blending off, from the idle seed, with the model's defaults (or `--guidance`):

* **By block.** The mean joint speed (m/s) at each chunk's first frame (the seam) and between its other frames
  (inside), over each `--block` seconds of the dance.
* **Own past against a real past.** At `--at` seconds, one chunk sampled twice with the same music and noise: after
  the rollout's own last `past_len` frames (encoded as a seed motion is) and after a real past, the opening frames of
  a dance of `--data` (a different one per song). Its inside speed in each case.

Means over the song-and-seed pairs with the half-widths of their 95 % t-intervals (`evaluate.mean_interval`).

    python benchmarks/experiments/rollout_probe.py longdancediff/assets/demo.pt runs/anchor_s0 --data toy_data
    python benchmarks/experiments/rollout_probe.py runs/demo --data toy_data --songs 1 --seeds 1 --seconds 4 --at 2 --block 2  # seconds
"""
import argparse, sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # benchmarks/: bench_common, the shared helpers
from bench_common import machine, run_start, store_result
from bench_sampling import bench_songs
from longdancediff.aist import AISTPP
from longdancediff.cli import _threads
from longdancediff.dance import Dance
from longdancediff.diffusion import NoiseSchedule
from longdancediff.evaluate import mean_interval
from longdancediff.metrics import body_speed, seam_speeds
from longdancediff.sampling import (chunk_music, decode_chunk, denoise_chunk, encode_seed, generate, load_dance_model,
                                    prepare_music)


def by_block(joints: np.ndarray, c, block_s: float) -> list[dict]:
    """Seam and inside speed (`metrics.seam_speeds`; chunks start at frame 0 when the seed is not kept) over each block
    of `block_s` seconds of a dance `(T, 24, 3)`, from the block's first chunk start on (a block of whole chunks, as
    the default 10 s of 20-frame chunks are, loses nothing)."""
    n, out = int(round(block_s * c.fps)), []
    for a in range(0, len(joints) - 1, n):
        first = -(-a // c.future_len) * c.future_len                  # the block's first chunk start
        seam, inside = seam_speeds(joints[max(a - 1, 0):a + n], c.future_len, first - a + (a > 0), c.fps)
        out.append(dict(start_s=a / c.fps, seam=float(seam.mean()), inside=float(inside.mean())))
    return out


@torch.no_grad()
def one_chunk(dm, feats: np.ndarray, past: Dance, start: int, seed: int, guidance) -> float:
    "Inside speed (m/s) of one chunk sampled at frame `start` of the song after the seed-like `past`."
    c = dm.config
    music = torch.from_numpy(chunk_music(prepare_music(feats, dm.music_norm), start, c))[None].float()
    p = encode_seed(past, dm.motion_norm)[None]
    sched = NoiseSchedule(c.T, c.schedule)
    w = c.guidance_weight if guidance is None else guidance
    x = denoise_chunk(dm.model, music, p, [torch.Generator().manual_seed(seed)], sched, c.sampler, c.sample_steps, w)
    return float(body_speed(decode_chunk(x, dm.motion_norm)[2][0], c.fps).mean())   # the chunk's (F, 24, 3) joints


def probe(path: Path, data: Path, songs: int, seeds: int, seconds: float, at: float, block: float, guidance,
          song_seed: int) -> dict:
    dm = load_dance_model(path)
    c = dm.config
    real = [s.load_motion() for s in AISTPP(data, "train").sequences[:songs]]
    blocks, own, rpast = [], [], []
    start = int(round(at * c.fps)) // c.future_len * c.future_len
    for i, song in enumerate(bench_songs(c, songs, seconds, song_seed)):
        r = real[i % len(real)]
        real_past = Dance(r.poses[:c.past_len], r.trans[:c.past_len], fps=r.fps)
        for sd in range(seeds):
            d = generate(dm, song["feats"], seed=sd, seam_blend=0, guidance=guidance)
            blocks.append(by_block(d.joints, c, block))
            own.append(one_chunk(dm, song["feats"], d[start - c.past_len:start], start, sd, guidance))
            rpast.append(one_chunk(dm, song["feats"], real_past, start, sd, guidance))
    n_blocks = min(len(b) for b in blocks)
    agg = [dict(start_s=blocks[0][k]["start_s"], seam=mean_interval([b[k]["seam"] for b in blocks]),
                inside=mean_interval([b[k]["inside"] for b in blocks])) for k in range(n_blocks)]
    return dict(checkpoint=str(path), guidance=c.guidance_weight if guidance is None else guidance, pairs=len(blocks),
                at_s=start / c.fps, blocks=agg, own_past_inside=mean_interval(own), real_past_inside=mean_interval(rpast),
                per_pair=dict(blocks=blocks, own_past_inside=own, real_past_inside=rpast))


def _ci(t) -> str:
    "A (mean, half-width) pair as text."
    m, h = t
    return f"{m:.3f}" if h != h else f"{m:.3f} ± {h:.3f}"


def show(r: dict):
    print(f"{r['checkpoint']} (w {r['guidance']:g}, {r['pairs']} pairs)")
    for b in r["blocks"]:
        print(f"  from {b['start_s']:5.1f} s: seam {_ci(b['seam'])} m/s, inside {_ci(b['inside'])} m/s")
    print(f"  one chunk at {r['at_s']:g} s: inside {_ci(r['own_past_inside'])} m/s after its own past, "
          f"{_ci(r['real_past_inside'])} m/s after a real past", flush=True)


def main(argv=None):
    argv = sys.argv[1:] if argv is None else list(argv)
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("checkpoints", nargs="+", type=Path, help="checkpoint files or run directories")
    ap.add_argument("--data", type=Path, required=True, help="dataset whose training dances give the real pasts")
    ap.add_argument("--songs", type=int, default=4, help="synthesized songs (default 4)")
    ap.add_argument("--seeds", type=int, default=2, help="sampling seeds per song (default 2)")
    ap.add_argument("--seconds", type=float, default=60.0, help="seconds of each dance (default 60)")
    ap.add_argument("--at", type=float, default=30.0, help="where the one chunk is sampled, seconds (default 30)")
    ap.add_argument("--block", type=float, default=10.0, help="seconds per block (default 10)")
    ap.add_argument("--guidance", type=float, help="guidance weight (default: the model's)")
    ap.add_argument("--song-seed", type=int, default=7, help="seed of the first song (default 7)")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    ap.add_argument("--out", help="store the results as JSON here")
    a = ap.parse_args(argv)
    if a.songs * a.seeds < 2: ap.error("--songs x --seeds: at least 2 pairs (an interval needs two)")
    if not 0 < a.at < a.seconds: ap.error("--at must lie inside the dance")
    _threads(a.threads)
    start = run_start()
    print("machine:", machine(), flush=True)
    rows = []
    for p in a.checkpoints:
        rows.append(probe(p, a.data, a.songs, a.seeds, a.seconds, a.at, a.block, a.guidance, a.song_seed))
        show(rows[-1])
    if a.out:
        store_result(a.out, dict(data=str(a.data), rows=rows), start, argv, __file__)
        print("wrote", a.out)


if __name__ == "__main__":
    sys.exit(main())
