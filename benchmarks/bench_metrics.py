#!/usr/bin/env python
"""Benchmark of longdancediff.metrics: time to compute the Table 1 features (kinetic 72-d and
geometric 32-d) of 40 dances of 1200 frames, vectorized against the plain-loop oracles that follow
the definitions line by line, and the agreement between the two.

The dances are procedural (`procedural_dance`, seeds 0..N-1) with 1 mm jitter, so that no two are
alike. The vectorized features are computed for all dances in one batched call (best of 3). The
loop oracles are slow (about a second per dance per feature type); in --quick mode they run on a
few dances and their time is scaled to all dances (printed as extrapolated).

    python benchmarks/bench_metrics.py --quick        # loops on 2 dances, extrapolated to 40
    python benchmarks/bench_metrics.py                # loops on all 40 dances (a few minutes)
"""
import argparse, time, warnings

import numpy as np

from longdancediff.metrics import (evaluate, geometric_features, geometric_features_loop, kinetic_features,
                                   kinetic_features_loop, prepare_dance, procedural_dance)


def best_of(fn, repeat=3):
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter(); out = fn(); best = min(best, time.perf_counter() - t)
    return best, out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="run the loop oracles on --loop-dances dances only and extrapolate")
    ap.add_argument("--dances", type=int, default=40)
    ap.add_argument("--frames", type=int, default=1200)
    ap.add_argument("--loop-dances", type=int, default=2, help="dances the loops run on in --quick mode")
    a = ap.parse_args()
    n, T = a.dances, a.frames
    print(f"building {n} procedural dances of {T} frames ...", flush=True)
    dances = np.stack([prepare_dance(procedural_dance("dance", T, seed=s, jitter_mm=1.0), T) for s in range(n)])

    t_kin, kin = best_of(lambda: kinetic_features(dances))
    t_geo, geo = best_of(lambda: geometric_features(dances))
    t_vec = t_kin + t_geo
    print(f"vectorized: kinetic {t_kin * 1e3:8.1f} ms, geometric {t_geo * 1e3:8.1f} ms, total {t_vec * 1e3:8.1f} ms for {n} dances")

    m = min(a.loop_dances, n) if a.quick else n
    t0 = time.perf_counter(); kin_loop = np.stack([kinetic_features_loop(d) for d in dances[:m]]); t_kl = time.perf_counter() - t0
    t0 = time.perf_counter(); geo_loop = np.stack([geometric_features_loop(d) for d in dances[:m]]); t_gl = time.perf_counter() - t0
    scale = n / m
    t_loop = (t_kl + t_gl) * scale
    tag = f" (measured on {m} dances, extrapolated x{scale:g})" if m < n else ""
    print(f"loops:      kinetic {t_kl * scale:8.1f} s,  geometric {t_gl * scale:8.1f} s,  total {t_loop:8.1f} s for {n} dances{tag}")

    rel = np.abs(kin[:m] - kin_loop) / np.maximum(np.abs(kin_loop), 1e-12)
    mism = int((geo[:m] != geo_loop).sum())
    print(f"agreement on {m} dances: kinetic max relative difference {rel.max():.2e}, geometric mismatches {mism}")

    gt = dances[: n // 2] if n >= 4 else dances
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t_eval, _ = best_of(lambda: evaluate(dances, gt, n_frames=T), repeat=1)
    print(f"evaluate(): the whole row (features, FID, Dist, freezing, PFC, foot sliding) for {n} vs {len(gt)} dances: {t_eval:.2f} s")

    speedup = t_loop / t_vec
    ok = "meets" if speedup >= 100 and rel.max() <= 1e-6 and mism == 0 else "MISSES"
    print(f"SUMMARY metrics: features of {n} x {T}-frame dances in {t_vec * 1e3:.0f} ms vectorized vs {t_loop:.0f} s in loops"
          f"{' (extrapolated)' if m < n else ''} -> {speedup:.0f}x faster, max rel diff {rel.max():.1e}; {ok} the >= 100x, 1e-6 target")


if __name__ == "__main__":
    main()
