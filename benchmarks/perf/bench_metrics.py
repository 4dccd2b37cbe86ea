#!/usr/bin/env python
"""Benchmark of longdancediff.metrics: the Table 1 features (kinetic 72-d, geometric 32-d) and
FID_k/FID_g/Dist_k/Dist_g of N procedural dances of 1200 frames, against Bailando's reference code
(given `--bailando PATH`, a directory holding Bailando's `utils/`) or, without it, against the
plain-loop oracles of tests/metric_oracles.py. Everything runs in one process on the same dances.

The dances are `procedural_dance("dance", T, seed=s, jitter_mm=1.0)` for s = 0..N-1, cut and moved
as the benchmark does (`prepare_dance`, float64), and given to Bailando's extract_kinetic_features
and extract_manual_features as joints (T, 24, 3), as its extract_aist_features does. FID and Dist
use the first half of the dances as the generated set and the second half as the ground truth;
Bailando's side is its normalize, calc_fid and calculate_avg_distance (utils/metrics_new.py).

Our features are timed on all N dances in one batched call (best of --repeat); the reference code
runs once per dance (it takes about two seconds a dance). A relative difference is
|ours - ref| / max(|ref|, 1e-12 * max |ref| of that feature type): values that are zero or near
zero in the reference are compared against the scale of their feature type, not against themselves.

    python benchmarks/perf/bench_metrics.py --bailando /path/to/Bailando      # about 2 s a dance for the reference
    python benchmarks/perf/bench_metrics.py --quick                           # loop oracles on 2 dances, extrapolated
"""
import argparse, contextlib, io, sys, time, warnings
from pathlib import Path

import numpy as np
import scipy
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # benchmarks/: bench_common, the shared helpers
from bench_common import machine
from longdancediff.metrics import diversity, fid, geometric_features, kinetic_features, prepare_dance, procedural_dance
from longdancediff.evaluate import evaluate

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests"))
from metric_oracles import geometric_features_loop, kinetic_features_loop  # noqa: E402

TARGET_SPEEDUP, TARGET_REL = 200.0, 1e-6


def best_of(fn, repeat=3):
    best, out = float("inf"), None
    for _ in range(repeat):
        t = time.perf_counter(); out = fn(); best = min(best, time.perf_counter() - t)
    return best, out


def rel_diff(ours, ref) -> tuple[float, int]:
    "Max relative difference (near-zero reference values measured against their feature type's scale) and how many were near zero."
    ours, ref = np.asarray(ours, np.float64), np.asarray(ref, np.float64)
    floor = 1e-12 * max(float(np.abs(ref).max()), 1e-300)
    den = np.maximum(np.abs(ref), floor)
    return float((np.abs(ours - ref) / den).max()), int((np.abs(ref) < floor).sum())


def load_bailando(path: Path):
    "Bailando's feature extraction and metrics, imported from `path/utils` (its modules import each other as `features.*`)."
    utils = path / "utils"
    if not (utils / "features" / "kinetic.py").is_file() or not (utils / "metrics_new.py").is_file():
        raise SystemExit(f"--bailando {path}: expected utils/features/kinetic.py and utils/metrics_new.py under it")
    sys.path.insert(0, str(utils))
    from features.kinetic import extract_kinetic_features
    from features.manual_new import extract_manual_features
    import metrics_new
    return extract_kinetic_features, extract_manual_features, metrics_new


def our_table(kin, geo, h, which):
    "FID_k, FID_g (which='fid') or Dist_k, Dist_g and the ground truth's Dist (which='dist') of the first h dances against the rest, ours."
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if which == "fid": return dict(FID_k=fid(kin[:h], kin[h:]), FID_g=fid(geo[:h], geo[h:]))
        return dict(Dist_k=diversity(kin[:h], kin[h:]), Dist_g=diversity(geo[:h], geo[h:]),
                    Dist_k_gt=diversity(kin[h:], kin[h:]), Dist_g_gt=diversity(geo[h:], geo[h:]))


def bailando_table(B, kin, geo, h, which):
    "The same numbers with Bailando's normalize, calc_fid, calculate_avg_distance (its prints silenced)."
    with contextlib.redirect_stdout(io.StringIO()), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        gk, pk = B.normalize(kin[h:], kin[:h]); gg, pg = B.normalize(geo[h:], geo[:h])
        if which == "fid": return dict(FID_k=float(np.real(B.calc_fid(pk, gk))), FID_g=float(np.real(B.calc_fid(pg, gg))))
        return dict(Dist_k=B.calculate_avg_distance(pk), Dist_g=B.calculate_avg_distance(pg),
                    Dist_k_gt=B.calculate_avg_distance(gk), Dist_g_gt=B.calculate_avg_distance(gg))


def timed_tables(fn, repeat):
    "FID and Dist from `fn(which)`, each timed (best of `repeat`): (t_fid, t_dist, numbers)."
    t_f, f = best_of(lambda: fn("fid"), repeat); t_d, d = best_of(lambda: fn("dist"), repeat)
    return t_f, t_d, {**f, **d}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--bailando", type=Path, default=None, help="a directory holding Bailando's utils/ (its reference code)")
    ap.add_argument("--dances", type=int, default=40)
    ap.add_argument("--frames", type=int, default=1200)
    ap.add_argument("--repeat", type=int, default=3, help="our timings: best of this many runs")
    ap.add_argument("--quick", action="store_true", help="without --bailando: run the loop oracles on --loop-dances dances and extrapolate")
    ap.add_argument("--loop-dances", type=int, default=2, help="dances the loop oracles run on in --quick mode")
    a = ap.parse_args()
    n, T = a.dances, a.frames
    if n < 4: raise SystemExit("--dances: need at least 4 (two sets of two for FID and Dist)")
    print("machine:", machine(np, scipy))
    print(f"command: {' '.join([Path(sys.executable).name] + sys.argv)}")
    print(f"building {n} procedural dances of {T} frames ...", flush=True)
    dances = np.stack([prepare_dance(procedural_dance("dance", T, seed=s, jitter_mm=1.0), T) for s in range(n)])
    h = n // 2

    t_kin, kin = best_of(lambda: kinetic_features(dances), a.repeat)
    t_geo, geo = best_of(lambda: geometric_features(dances), a.repeat)
    t_ours = t_kin + t_geo
    t_fid, t_dist, ours_tab = timed_tables(lambda w: our_table(kin, geo, h, w), max(a.repeat, 5))
    t_tab = t_fid + t_dist
    print(f"ours:      kinetic {t_kin / n * 1e3:8.3f} ms/dance, geometric {t_geo / n * 1e3:8.3f} ms/dance, "
          f"features {t_ours / n * 1e3:8.3f} ms/dance; FID_k+FID_g {t_fid * 1e3:6.2f} ms, 4 Dist {t_dist * 1e3:6.2f} ms")

    if a.bailando is not None:
        bk, bm, B = load_bailando(a.bailando)
        print(f"reference: Bailando's code from {a.bailando} on {n} dances ...", flush=True)
        t0 = time.perf_counter(); ref_kin = np.stack([bk(d) for d in dances]); t_rk = time.perf_counter() - t0
        t0 = time.perf_counter(); ref_geo = np.stack([bm(d) for d in dances]); t_rg = time.perf_counter() - t0
        t_ref = t_rk + t_rg
        t_rfid, t_rdist, ref_tab = timed_tables(lambda w: bailando_table(B, ref_kin, ref_geo, h, w), max(a.repeat, 5))
        t_rtab = t_rfid + t_rdist
        print(f"Bailando:  kinetic {t_rk / n * 1e3:8.1f} ms/dance, geometric {t_rg / n * 1e3:8.1f} ms/dance, "
              f"features {t_ref / n * 1e3:8.1f} ms/dance; FID_k+FID_g {t_rfid * 1e3:6.2f} ms, 4 Dist {t_rdist * 1e3:6.2f} ms")
        rk, zk = rel_diff(kin, ref_kin); rg, zg = rel_diff(geo, ref_geo)
        mism = int((geo != ref_geo).sum())
        print(f"features:  kinetic max rel diff {rk:.1e} ({zk} near-zero values), geometric max rel diff {rg:.1e} "
              f"({zg} zero values), geometric values that differ: {mism} of {geo.size}")
        # the metrics from each side's own features, and ours from Bailando's features (isolates the metric code)
        ours_on_ref = {**our_table(ref_kin, ref_geo, h, "fid"), **our_table(ref_kin, ref_geo, h, "dist")}
        worst = 0.0
        for k in ref_tab:
            r1, _ = rel_diff(ours_tab[k], ref_tab[k]); r2, _ = rel_diff(ours_on_ref[k], ref_tab[k]); worst = max(worst, r1, r2)
            print(f"  {k:9s} Bailando {ref_tab[k]:14.8f}  ours {ours_tab[k]:14.8f}  rel diff {r1:.1e}  "
                  f"(ours on Bailando's features: rel diff {r2:.1e})")
        # Bailando's features are float32 and its normalize keeps them so; ours work in float64. The same reference
        # metric code on float64 copies shows how much of the difference above is that float32 arithmetic.
        ref64 = bailando_table(B, ref_kin.astype(np.float64), ref_geo.astype(np.float64), h, "fid")
        ref64.update(bailando_table(B, ref_kin.astype(np.float64), ref_geo.astype(np.float64), h, "dist"))
        print(f"  Bailando's metric code on float64 copies of its features: max rel diff to ours "
              f"{max(rel_diff(ours_on_ref[k], ref64[k])[0] for k in ref64):.1e}")
        sp_feat, sp_tab = t_ref / t_ours, t_rtab / t_tab
        sp_all = (t_ref + t_rtab) / (t_ours + t_tab)
        worst_all = max(rk, rg, worst)
        print(f"speed-up:  features {sp_feat:.0f}x, FID {t_rfid / t_fid:.1f}x, Dist {t_rdist / t_dist:.1f}x, "
              f"features + FID/Dist end to end {sp_all:.0f}x")
        ok = "meets" if sp_feat >= TARGET_SPEEDUP and worst_all <= TARGET_REL and mism == 0 else "MISSES"
        print(f"SUMMARY metrics: features of {n} x {T}-frame dances {t_ours / n * 1e3:.2f} ms/dance vs Bailando "
              f"{t_ref / n * 1e3:.0f} ms/dance -> {sp_feat:.0f}x (end to end with FID/Dist {sp_all:.0f}x; FID/Dist alone "
              f"{sp_tab:.1f}x: FID is one scipy sqrtm on both sides); max rel diff {worst_all:.1e} over every feature and metric, {mism} geometric mismatches; "
              f"{ok} the >= {TARGET_SPEEDUP:.0f}x, {TARGET_REL:g} target")
    else:
        print("Bailando: skipped (no --bailando PATH); comparing with the loop oracles of tests/metric_oracles.py")
        m = min(a.loop_dances, n) if a.quick else n
        t0 = time.perf_counter(); kin_loop = np.stack([kinetic_features_loop(d) for d in dances[:m]]); t_kl = time.perf_counter() - t0
        t0 = time.perf_counter(); geo_loop = np.stack([geometric_features_loop(d) for d in dances[:m]]); t_gl = time.perf_counter() - t0
        tag = f" (measured on {m} dances)" if m < n else ""
        print(f"loops:     kinetic {t_kl / m * 1e3:8.1f} ms/dance, geometric {t_gl / m * 1e3:8.1f} ms/dance, "
              f"features {(t_kl + t_gl) / m * 1e3:8.1f} ms/dance{tag}")
        rk, zk = rel_diff(kin[:m], kin_loop)
        mism = int((geo[:m] != geo_loop).sum())
        print(f"agreement on {m} dances: kinetic max rel diff {rk:.1e} ({zk} near-zero values), geometric mismatches {mism}")
        sp = (t_kl + t_gl) / m / (t_ours / n)
        print(f"SUMMARY metrics: features {t_ours / n * 1e3:.2f} ms/dance vs loop oracles {(t_kl + t_gl) / m * 1e3:.0f} ms/dance "
              f"-> {sp:.0f}x; max rel diff {rk:.1e}, {mism} geometric mismatches (Bailando row skipped)")

    gt = dances[h:]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t_eval, _ = best_of(lambda: evaluate(dances[:h], gt, n_frames=T), repeat=1)
    print(f"evaluate(): the whole row (features, FID, Dist, freezing, PFC, foot sliding) for {h} vs {len(gt)} dances: {t_eval:.2f} s")


if __name__ == "__main__":
    main()
