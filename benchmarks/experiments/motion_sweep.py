#!/usr/bin/env python
"""Motion against its data over checkpoints and guidance weights: a training-length curve, a guidance choice.

For every checkpoint and every guidance weight, the measures of `bench_sampling.py --data-only` (notebook 10's
"Motion against its data"): song-and-seed pairs generated with the model's defaults (and that weight), each against
the reference dances of a toy dataset: speed ratio, glitch rate, foot-sliding ratio and freezing share, the seam
ratio from a second generation with `seam_blend=0`, Beat Align over the toy truth's, and FID_k of the set; means
with 95 % t-intervals over the pairs. Checkpoints are run directories, `checkpoint.pt` files or the snapshots
`snap_<step>.pt` (copies of a run's checkpoint.pt taken as it trains); each row names the run and its step.

With `--choose`, the guidance rule of the plan `benchmarks/results/guidance_motion_plan.md` (fixed before the
study ran) picks one weight from the rows of each checkpoint, pooled over the checkpoints given:

* each weight's pooled means are held against the targets the bundled model is meant to meet (`TARGETS`: speed
  ratio 0.8 to 1.25, glitch rate at most 0.5 %, seam ratio at most 1.3, foot-sliding ratio at most 2, freezing 0,
  Beat Align at least 0.9 of the truth's);
* the weight that meets the most is chosen; ties go to the dances closest to the data in speed and at the seams,
  the smallest |log(speed ratio)| + |log(seam ratio)|, then to the smaller weight.

    python benchmarks/experiments/motion_sweep.py runs/anchor_s0/snap_*.pt --data toy_data --out benchmarks/results/train_curve.json
    python benchmarks/experiments/motion_sweep.py runs/anchor_s0 runs/anchor_s1 --guidance 1,1.5,2,2.5,3,4 --song-seed 100 \\
        --data toy_data --choose --out benchmarks/results/guidance_motion.json
    python benchmarks/experiments/motion_sweep.py runs/demo --songs 2 --seeds 1 --seconds 2 --toy-n 2 --toy-seconds 2   # seconds
"""
import argparse, math, re, sys, tempfile, time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # benchmarks/: bench_common, the shared helpers
from bench_common import machine, run_start, store_result
from bench_sampling import PAIR_KEYS, against_data, bench_songs, reference_set, _ci, _positive
from longdancediff.cli import _threads
from longdancediff.sampling import load_dance_model

ROW_KEYS = ("speed_ratio", "glitch_rate", "seam_ratio", "foot_sliding_ratio", "freezing", "beat_align_ratio")


def checkpoint_step(path: Path) -> int:
    "The training step a checkpoint holds (read from the file)."
    from longdancediff.checkpoints import load_checkpoint
    return int(load_checkpoint(path)["step"])


def expand(paths: list[str]) -> list[Path]:
    "Checkpoint files of the arguments: a run directory gives its checkpoint.pt; snapshots are sorted by step."
    out = []
    for p in map(Path, paths):
        f = p / "checkpoint.pt" if p.is_dir() else p
        if not f.is_file(): raise SystemExit(f"motion_sweep: {f}: no such checkpoint")
        out.append(f)
    snap = lambda f: int(m.group(1)) if (m := re.fullmatch(r"snap_(\d+)\.pt", f.name)) else math.inf
    return sorted(out, key=lambda f: (str(f.parent), snap(f)))


def weights(s: str) -> list[float | None]:
    "`--guidance` '1,2.5,4' -> [1.0, 2.5, 4.0]; 'model' -> [None] (the checkpoint's own weight)."
    if s == "model": return [None]
    try: ws = [float(x) for x in s.split(",")]
    except ValueError: raise argparse.ArgumentTypeError(f"{s!r}: comma-separated numbers, or 'model'") from None
    if not all(w >= 0 and math.isfinite(w) for w in ws): raise argparse.ArgumentTypeError(f"{s!r}: weights must be >= 0")
    return ws


def row(ckpt: Path, step: int, r: dict) -> dict:
    "One row of the sweep: the checkpoint, its step, the weight used and each measure's (mean, half-width, n)."
    return dict(checkpoint=str(ckpt), run=ckpt.parent.name, step=step, guidance=r["meta"]["guidance_used"],
                **{k: r["summary"][k] for k in ROW_KEYS}, FID_k=r["FID_k"], wall=r["wall"],
                pairs=r["pairs"])


TARGETS = {  # measure: (lowest, highest) the bundled model is meant to reach (the plan's table)
    "speed_ratio": (0.8, 1.25), "glitch_rate": (0.0, 0.005), "seam_ratio": (0.0, 1.3), "foot_sliding_ratio": (0.0, 2.0),
    "freezing": (0.0, 0.0), "beat_align_ratio": (0.9, math.inf)}


def score(speed: float, seam: float) -> float:
    "The plan's distance from the data: |log speed ratio| + |log seam ratio| (0 for dances that match it)."
    return abs(math.log(speed)) + abs(math.log(seam))


def targets_met(means: dict) -> dict:
    "Which of `TARGETS` the pooled means `means` meet: {measure: bool}."
    return {k: lo <= means[k] <= hi for k, (lo, hi) in TARGETS.items()}


def choose(rows: list[dict]) -> dict:
    """The plan's rule over `rows` (pooled over checkpoints by weight): per weight the pooled mean of each measure,
    the targets it meets, its score; the chosen weight meets the most targets, ties going to the smaller score (to
    three decimals), then to the smaller weight."""
    by_w = {}
    for r in rows: by_w.setdefault(r["guidance"], []).append(r)
    table = []
    for w, rs in sorted(by_w.items()):
        pooled = {k: float(np.mean([p[k] for r in rs for p in r["pairs"] if p[k] is not None])) for k in ROW_KEYS}
        met = targets_met(pooled)
        table.append(dict(guidance=w, **pooled, met=met, n_met=sum(met.values()),
                          score=score(pooled["speed_ratio"], pooled["seam_ratio"])))
    best = min(table, key=lambda t: (-t["n_met"], round(t["score"], 3), t["guidance"]))
    return dict(table=table, chosen=best["guidance"], targets={k: list(v) for k, v in TARGETS.items()},
                missed_by_chosen=[k for k, ok in best["met"].items() if not ok],
                rule="chosen: the weight meeting the most targets (speed ratio 0.8-1.25, glitch <= 0.5 %, seam ratio "
                     "<= 1.3, foot-sliding ratio <= 2, freezing 0, Beat Align / truth >= 0.9) of the pooled means; ties: "
                     "the smallest |log speed ratio| + |log seam ratio| (to three decimals), then the smaller weight")


def print_head():
    heads = ("run", "step", "w") + tuple(PAIR_KEYS[k][0].split(" (")[0] for k in ROW_KEYS) + ("FID_k",)
    print("  " + " | ".join(heads))


def print_rows(rows: list[dict]):
    for r in rows:
        cells = [r["run"], str(r["step"]), f"{r['guidance']:g}"]
        cells += [_ci(r[k][0], r[k][1], PAIR_KEYS[k][1], PAIR_KEYS[k][2]) for k in ROW_KEYS]
        cells.append("-" if r["FID_k"] is None else f"{r['FID_k']:.0f}")
        print("  " + " | ".join(cells), flush=True)


def print_choice(ch: dict):
    print(f"\n[guidance rule] {ch['rule']}")
    for t in ch["table"]:
        print(f"  w {t['guidance']:g}: speed ratio {t['speed_ratio']:.3f}, seam ratio {t['seam_ratio']:.3f}, "
              f"glitch {100 * t['glitch_rate']:.2f}%, freezing {100 * t['freezing']:.1f}%, "
              f"foot sliding {t['foot_sliding_ratio']:.2f}, BA/truth {t['beat_align_ratio']:.3f}, score {t['score']:.3f}; "
              f"targets met {t['n_met']} of {len(t['met'])}")
    missed = ", ".join(ch["missed_by_chosen"]) or "none"
    print(f"  chosen: w = {ch['chosen']:g} (targets missed: {missed})")


def main(argv=None):
    argv = sys.argv[1:] if argv is None else list(argv)
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("checkpoints", nargs="+", help="run directories, checkpoint.pt or snap_<step>.pt files")
    ap.add_argument("--guidance", type=weights, default=[None],
                    help="comma-separated guidance weights, or 'model' (default: each checkpoint's own)")
    ap.add_argument("--songs", type=_positive(int), default=4, help="synthesized songs (default 4)")
    ap.add_argument("--seeds", type=_positive(int), default=2, help="seeds per song (default 2)")
    ap.add_argument("--seconds", type=_positive(float), default=20.0, help="seconds of dance per pair (default 20)")
    ap.add_argument("--song-seed", type=int, default=7, help="seed of the first song (default 7: bench_sampling's songs)")
    ap.add_argument("--data", help="toy dataset whose dances are the reference (default: one made like the bundled "
                                   "model's training data)")
    ap.add_argument("--split", default="all", help="split(s) of the reference dataset (default all)")
    ap.add_argument("--toy-n", type=_positive(int), default=64, help="dances of the made reference dataset (default 64)")
    ap.add_argument("--toy-seconds", type=_positive(float), default=30.0, help="seconds of each (default 30)")
    ap.add_argument("--choose", action="store_true", help="apply the plan's guidance rule to the rows")
    ap.add_argument("--threads", type=_positive(int), default=1, help="torch threads (default 1)")
    ap.add_argument("--out", help="store the rows (and the choice) as JSON here")
    a = ap.parse_args(argv)
    _threads(a.threads)
    start = run_start()
    print("machine:", machine(), flush=True)
    ckpts = expand(a.checkpoints)
    with tempfile.TemporaryDirectory() as tmp:
        ref, ref_info = reference_set(a.data, a.split, Path(tmp), a.toy_n, a.toy_seconds)
    songs, rows, t0 = None, [], time.perf_counter()
    print(f"[motion sweep] {len(ckpts)} checkpoint(s) x {len(a.guidance)} weight(s); {a.songs} songs (seeds from "
          f"{a.song_seed}) x {a.seeds} seeds x {a.seconds:g} s; reference: {ref_info['n']} dances", flush=True)
    print_head()
    for f in ckpts:
        dm = load_dance_model(f)
        songs = songs or bench_songs(dm.config, a.songs, a.seconds, song_seed=a.song_seed)
        step = checkpoint_step(f)
        for w in a.guidance:
            rows.append(row(f, step, against_data(dm, songs, a.seeds, ref, beat_control=False, guidance=w)))
            print_rows(rows[-1:])
    print(f"  ({time.perf_counter() - t0:.0f} s) means with 95 % t-intervals over the {a.songs * a.seeds} pairs; "
          "seam ratio from seam_blend=0; ratios against the reference set (bench_sampling's definitions)")
    ch = choose(rows) if a.choose else None
    if ch: print_choice(ch)
    if a.out:
        from longdancediff.evaluate import _clean
        out = dict(settings=dict(songs=[s["bpm"] for s in songs], song_seed=a.song_seed, seeds=a.seeds,
                                 seconds=a.seconds, threads=a.threads), reference=ref_info, rows=rows, choice=ch)
        store_result(a.out, _clean(out), start, argv, __file__)
        print("wrote", a.out)


if __name__ == "__main__":
    sys.exit(main())
