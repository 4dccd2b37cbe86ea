#!/usr/bin/env python
"""Each model at its own guidance weight: chosen on the validation pieces, scored on the test pieces.

A guidance weight is a sampling setting, and one weight does not fit every model: it trades how strongly the dance
follows the music against how calm and clean the body stays. Comparing two models at a weight chosen for one of them
can therefore mislead. This benchmark makes, for every model and every weight in `--weights`, one dance of
`--seconds` to each piece of a toy dataset's validation and test splits (`--seeds` dances per piece, the same seeds
for every model and weight), from the idle seed. It then follows the rule that chose the demo preset's weight: the
weight with the highest mean Beat Align on the validation pieces. The test pieces are scored at that weight.

Per dance: Beat Align (against the paper features' beats of the piece), beat lag (the median signed distance, in
frames, from each kinematic beat of the dance's second half to the nearest music beat; positive: the body is late),
mean joint speed (m/s), foot sliding and PFC (x 10^4, as EDGE reports it). Per model, on the test dances: FID_k, FID_g, Dist_k and Dist_g against
the test pieces' ground truth (few dances: rough). The last table compares each model with the first, paired by
piece and seed, at each model's chosen weight: mean difference and 95 % t interval.

    longdancediff make-toy-data toy_data --n 64 --seconds 30 --seed 0        # the demo model's data
    python benchmarks/experiments/guidance_sweep.py --data toy_data --model bundled --model full=benchmarks/models/demo_full.pt --jobs 2

`--model LABEL=PATH` takes a checkpoint or run directory; `bundled` alone is the bundled demo model. With `--cache DIR`
each (model, weight) run is kept in DIR, and a later call with the same pieces, seeds and length reuses the runs whose
checkpoint file is unchanged: add a model to a finished sweep and only the new model's dances are made.

`--group NAME=LABEL,LABEL,...` (twice) compares two networks trained with several seeds each, the model as the unit:
per model the mean of each test score, per group the mean over its models, and the difference (second - first) with
a 95 % Welch t interval over the model means. For Beat Align, foot sliding and PFC the difference itself; for beat
lag and speed, whose best value is the data's, the difference in each model's distance from the data's mean.
"""
import argparse, json, shlex, sys, time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np
from scipy import stats

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # benchmarks/: bench_common, the shared helpers
from bench_common import command_line, machine, run_start, store_result

PER_DANCE = ("BeatAlign", "beat_lag", "speed", "FootSliding", "PFC")
SCALE = {"PFC": 1e4}          # tables and summaries give PFC x 10^4, as EDGE reports it; the per-dance rows keep pfc()'s value
SET_SCORES = ("FID_k", "FID_g", "Dist_k", "Dist_g")


def parse_model(s: str) -> tuple[str, str | None]:
    "'bundled' -> ('bundled', None); 'LABEL=PATH' -> (LABEL, PATH)."
    if s == "bundled": return "bundled", None
    label, sep, path = s.partition("=")
    if not sep or not label or not path: raise argparse.ArgumentTypeError(f"--model {s!r}: give 'bundled' or LABEL=PATH")
    if not Path(path).exists(): raise argparse.ArgumentTypeError(f"--model {s!r}: {path} does not exist")
    return label, path


def pieces(data: Path, split: str) -> list[tuple[str, Path, Path]]:
    "(name, music file, ground-truth motion file) of each sequence of a split of a dataset in the AIST++ layout."
    from longdancediff.evaluate import find_music
    f = data / "splits" / f"crossmodal_{split}.txt"
    if not f.exists(): raise SystemExit(f"{f}: no such split file (is {data} a dataset in the AIST++ layout?)")
    out = []
    for name in f.read_text().split():
        gt = data / "motions" / f"{name}.pkl"
        music = find_music(gt, data / "all_musics")
        if not gt.exists() or music is None: raise SystemExit(f"{data}: sequence {name} of split {split!r} lacks its motion or music file")
        out.append((name, music, gt))
    return out


def beat_lag(joints: np.ndarray, music_feats: np.ndarray) -> float:
    "Median signed frames from the kinematic beats of the second half of `(T, 24, 3)` to the nearest music beat."
    from longdancediff.metrics import motion_beats, music_beats
    kb, n = motion_beats(joints)
    mb = music_beats(music_feats, n)
    kb = kb[kb >= n // 2]
    if len(kb) == 0 or len(mb) == 0: return float("nan")
    d = kb[:, None] - mb[None, :]
    return float(np.median(d[np.arange(len(kb)), np.abs(d).argmin(1)]))


def per_dance(joints: np.ndarray, music_feats: np.ndarray) -> dict:
    from longdancediff.metrics import beat_align, foot_sliding, pfc
    return {"BeatAlign": beat_align(joints, music_feats), "beat_lag": beat_lag(joints, music_feats),
            "speed": float(np.linalg.norm(np.diff(joints, axis=0), axis=-1).mean() * 60),
            "FootSliding": foot_sliding(joints), "PFC": pfc(joints)}


def task_key(task: dict) -> str:
    "What a stored run must match to be reused: the checkpoint (path, size, time), weight, pieces, seeds and length."
    ck = task["checkpoint"]
    st = Path(ck).stat() if ck else None
    return json.dumps(dict(task, checkpoint=ck and str(Path(ck).resolve()), ck_stat=st and [st.st_size, st.st_mtime_ns]),
                      sort_keys=True)


def cache_file(cache: Path, task: dict) -> Path: return cache / f"{task['label']}_w{task['w']:g}.npz"


def load_cached(cache: Path | None, task: dict) -> dict | None:
    "A stored run of `task` from `cache` when its key matches, else None."
    f = cache and cache_file(cache, task)
    if not f or not f.exists(): return None
    with np.load(f, allow_pickle=False) as z:
        if str(z["key"]) != task_key(task): return None
        return dict(label=task["label"], w=task["w"], rows=json.loads(str(z["rows"])), wall_s=float(z["wall_s"]),
                    test_joints=list(z["test_joints"]))


def store(cache: Path, task: dict, r: dict) -> None:
    "Write a run to `cache` atomically (a temporary file renamed into place)."
    cache.mkdir(parents=True, exist_ok=True)
    f = cache_file(cache, task)
    tmp = f.with_name(f.stem + ".tmp.npz")
    np.savez(tmp, key=task_key(task), rows=json.dumps(r["rows"]), wall_s=r["wall_s"], test_joints=np.stack(r["test_joints"]))
    tmp.replace(f)


def run(task: dict) -> dict:
    "Dances of one model at one weight to every piece and seed, scored per dance."
    import torch
    torch.set_num_threads(task["threads"])
    from longdancediff.sampling import load_dance_model, generate
    from longdancediff.cli import bundled_checkpoint
    from longdancediff.evaluate import load_music
    dm = load_dance_model(task["checkpoint"] or bundled_checkpoint())
    n = int(round(task["seconds"] * dm.config.fps))
    todo = [(split, name, music, s) for split, ps in task["pieces"].items() for name, music, _ in ps for s in task["seeds"]]
    t0 = time.perf_counter()
    dances = generate(dm, [Path(m) for _, _, m, _ in todo], seconds=task["seconds"], guidance=task["w"],
                      seed=[s for *_, s in todo])
    wall = time.perf_counter() - t0
    feats = {m: load_music(m) for _, _, m, _ in todo}
    rows = [dict(split=split, name=name, seed=s, **per_dance(np.asarray(d.joints)[:n], feats[m]))
            for (split, name, m, s), d in zip(todo, dances)]
    test = [np.asarray(d.joints)[:n] for (split, *_), d in zip(todo, dances) if split == "test"]
    return dict(label=task["label"], w=task["w"], rows=rows, test_joints=test, wall_s=wall)


def ci(x) -> tuple[float, float]:
    "Mean and 95 % t half-width of the finite values (`evaluate.mean_interval`)."
    from longdancediff.evaluate import mean_interval
    return mean_interval(x)


def col(rows: list[dict], k: str) -> list[float]:
    "Score `k` of each row, in the unit the tables use (`SCALE`)."
    return [x[k] * SCALE.get(k, 1) for x in rows]


def fmt(m, h, nd=3) -> str: return f"{m:.{nd}f} ± {h:.{nd}f}"


TO_DATA = ("beat_lag", "speed")   # scores whose best value is the data's: groups compare the distance from it


def parse_group(s: str) -> tuple[str, list[str]]:
    "'NAME=A,B,C' -> ('NAME', ['A', 'B', 'C'])."
    name, sep, labels = s.partition("=")
    members = [m for m in labels.split(",") if m]
    if not sep or not name or len(members) < 2: raise argparse.ArgumentTypeError(f"--group {s!r}: give NAME=LABEL,LABEL,... (two or more)")
    return name, members


def welch(a, b) -> tuple[float, float, float]:
    "mean(b) - mean(a), its 95 % Welch t half-width, and the Welch degrees of freedom."
    a, b = np.asarray(a, float), np.asarray(b, float)
    va, vb = a.var(ddof=1) / len(a), b.var(ddof=1) / len(b)
    df = (va + vb) ** 2 / (va ** 2 / (len(a) - 1) + vb ** 2 / (len(b) - 1)) if va + vb > 0 else float("inf")
    return float(b.mean() - a.mean()), float(stats.t.ppf(0.975, df) * np.sqrt(va + vb)), float(df)


def compare_groups(model_means: dict, data: dict, groups: list) -> dict:
    """Per score: each group's mean over its models, and the difference second - first with its Welch interval.
    `model_means[label][score]`: a model's mean test score; `data[score]`: the ground truth's mean (for `TO_DATA`)."""
    (g0, m0), (g1, m1) = groups
    out = {}
    for k in PER_DANCE:
        val = (lambda lab: abs(model_means[lab][k] - data[k])) if k in TO_DATA else (lambda lab: model_means[lab][k])
        a, b = [val(lab) for lab in m0], [val(lab) for lab in m1]
        d, h, df = welch(a, b)
        out[k] = dict(measure="distance from the data" if k in TO_DATA else "score", **{g0: a, g1: b},
                      diff=d, half=h, df=df)
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", type=Path, required=True, help="a dataset in the AIST++ layout with val and test splits")
    ap.add_argument("--model", type=parse_model, action="append", required=True,
                    help="'bundled' or LABEL=PATH (a checkpoint or run directory); repeat; the first is the reference")
    ap.add_argument("--weights", type=lambda s: [float(v) for v in s.split(",")], default=[2.0, 2.5, 3.0, 4.0, 5.0],
                    help="comma-separated guidance weights (default 2,2.5,3,4,5)")
    ap.add_argument("--seeds", type=int, default=1, help="dances per piece (seeds 0..N-1; default 1)")
    ap.add_argument("--seconds", type=float, default=20.0, help="dance length (default 20, the evaluation length)")
    ap.add_argument("--jobs", type=int, default=1, help="processes, one (model, weight) each (default 1)")
    ap.add_argument("--threads", type=int, default=1, help="torch threads per process (default 1)")
    ap.add_argument("--norm-eps", type=float, default=0.01, help="FID/Dist feature standardization floor (default 0.01)")
    ap.add_argument("--cache", type=Path, default=None,
                    help="keep each (model, weight) run here and reuse a stored one that matches (same checkpoint file, "
                         "weight, pieces, seeds, length): a sweep stopped halfway, or one with a model added, redoes "
                         "only what is missing")
    ap.add_argument("--group", type=parse_group, action="append", default=[],
                    help="NAME=LABEL,LABEL,...: give two, to compare two networks over their models (the model as the unit)")
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "results" / "guidance_sweep.json")
    a = ap.parse_args(argv)
    start = run_start()
    labels = [m[0] for m in a.model]
    if len(set(labels)) != len(labels): ap.error(f"--model labels must differ, got {labels}")
    if a.group and len(a.group) != 2: ap.error(f"--group: give exactly two, got {len(a.group)}")
    for name, members in a.group:
        if set(members) - set(labels): ap.error(f"--group {name}: no --model labelled {sorted(set(members) - set(labels))}")
    import torch
    from longdancediff import __version__
    from longdancediff.evaluate import evaluate, load_dance, load_music
    print(f"machine: {machine()} | longdancediff {__version__} | "
          f"{a.jobs} jobs x {a.threads} threads", flush=True)
    ps = {s: pieces(a.data, s) for s in ("val", "test")}
    jobs_pieces = {s: [(n, str(m), str(g)) for n, m, g in v] for s, v in ps.items()}
    tasks = [dict(label=lab, checkpoint=ck, w=w, pieces=jobs_pieces, seeds=list(range(a.seeds)), seconds=a.seconds,
                  threads=a.threads) for lab, ck in a.model for w in a.weights]
    t0 = time.perf_counter()
    results = {}
    for t in tasks:
        r = load_cached(a.cache, t)
        if r is not None: results[(t["label"], t["w"])] = r
    if results: print(f"reusing {len(results)} stored runs from {a.cache}", flush=True)
    todo = [t for t in tasks if (t["label"], t["w"]) not in results]
    with ProcessPoolExecutor(max(1, min(a.jobs, len(todo)))) as ex:
        futures = {ex.submit(run, t): t for t in todo}
        for fut in as_completed(futures):
            r, t = fut.result(), futures[fut]
            results[(t["label"], t["w"])] = r
            if a.cache: store(a.cache, t, r)
            print(f"  {t['label']} w = {t['w']:g}: {r['wall_s']:.0f} s", flush=True)
    print(f"{len(tasks)} runs of {sum(len(v) for v in ps.values()) * a.seeds} dances of {a.seconds:g} s in "
          f"{time.perf_counter() - t0:.0f} s\n")
    n = int(round(a.seconds * 60))
    truth = {s: [per_dance(load_dance(g)[:n], load_music(Path(m))) for _, m, g in v] for s, v in ps.items()}
    gt = [load_dance(g)[:n] for _, _, g in ps["test"]]

    print(f"Validation pieces ({len(ps['val'])} x {a.seeds} dances): mean ± 95 % t interval")
    print(f"{'model':10s} {'w':>4s}  {'Beat Align':>15s}  {'beat lag (fr)':>15s}  {'speed (m/s)':>13s}  {'foot sliding':>13s}  {'gen. s':>6s}")
    chosen, summary = {}, {"models": {}}
    for lab in labels:
        best = None
        for w in a.weights:
            r = results[(lab, w)]
            v = [x for x in r["rows"] if x["split"] == "val"]
            ba = ci(col(v, "BeatAlign"))
            if best is None or ba[0] > best[1]: best = (w, ba[0])
            summary["models"].setdefault(lab, {}).setdefault("val", {})[str(w)] = {k: ci(col(v, k)) for k in PER_DANCE}
            print(f"{lab:10s} {w:4g}  {fmt(*ba):>15s}  {fmt(*ci(col(v, 'beat_lag')), 1):>15s}  "
                  f"{fmt(*ci(col(v, 'speed')), 2):>13s}  {fmt(*ci(col(v, 'FootSliding')), 2):>13s}  {r['wall_s']:6.0f}")
        chosen[lab] = best[0]
    tv = truth["val"]
    print(f"{'data':10s} {'':>4s}  {fmt(*ci(col(tv, 'BeatAlign'))):>15s}  {fmt(*ci(col(tv, 'beat_lag')), 1):>15s}  "
          f"{fmt(*ci(col(tv, 'speed')), 2):>13s}  {fmt(*ci(col(tv, 'FootSliding')), 2):>13s}")
    print("\nchosen (highest validation Beat Align): " + ", ".join(f"{lab} w = {w:g}" for lab, w in chosen.items()))

    print(f"\nTest pieces ({len(ps['test'])} x {a.seeds} dances) at each model's chosen weight")
    head = "  ".join(f"{k:>15s}" for k in PER_DANCE) + "  " + "  ".join(f"{k:>9s}" for k in SET_SCORES)
    print(f"{'model':10s} {'w':>4s}  {head}")
    tests = {}
    for lab in labels:
        r = results[(lab, chosen[lab])]
        t = [x for x in r["rows"] if x["split"] == "test"]
        tests[lab] = t
        sets = evaluate(r["test_joints"], gt * a.seeds, None, seconds=a.seconds, norm_eps=a.norm_eps)
        cells = "  ".join(f"{fmt(*ci(col(t, k)), {'beat_lag': 1, 'PFC': 2}.get(k, 3)):>15s}" for k in PER_DANCE)
        print(f"{lab:10s} {chosen[lab]:4g}  {cells}  " + "  ".join(f"{sets[k]:9.1f}" for k in SET_SCORES))
        summary["models"][lab].update(chosen_w=chosen[lab],
                                      test={k: ci(col(t, k)) for k in PER_DANCE} | {k: sets[k] for k in SET_SCORES},
                                      sweep={str(w): results[(lab, w)]["rows"] for w in a.weights},
                                      gen_s={str(w): results[(lab, w)]["wall_s"] for w in a.weights})
    tt = truth["test"]
    print(f"{'data':10s} {'':>4s}  " + "  ".join(f"{fmt(*ci(col(tt, k)), {'beat_lag': 1, 'PFC': 2}.get(k, 3)):>15s}" for k in PER_DANCE))
    summary["truth"] = {s: {k: ci(col(v, k)) for k in PER_DANCE} for s, v in truth.items()}
    ref = labels[0]
    if len(labels) > 1:
        print(f"\nPaired by test piece and seed, against {ref}: mean difference and 95 % t interval")
        summary["paired"] = {}
        for lab in labels[1:]:
            key = lambda x: (x["name"], x["seed"])
            r0 = {key(x): x for x in tests[ref]}
            diffs = {k: [SCALE.get(k, 1) * (x[k] - r0[key(x)][k]) for x in tests[lab]] for k in PER_DANCE}
            summary["paired"][lab] = {k: ci(v) for k, v in diffs.items()}
            print(f"  {lab} - {ref}: " + ", ".join(f"{k} {m:+.3f} [{m - h:+.3f}, {m + h:+.3f}]"
                                                  for k, (m, h) in summary["paired"][lab].items()))
    if a.group:
        (g0, _), (g1, _) = a.group
        means = {lab: {k: summary["models"][lab]["test"][k][0] for k in PER_DANCE} for lab in labels}
        summary["groups"] = compare_groups(means, {k: summary["truth"]["test"][k][0] for k in PER_DANCE}, a.group)
        print(f"\nNetworks, the model as the unit: {g1} - {g0}, 95 % Welch t interval over the model means "
              f"(beat lag and speed: the distance from the data's mean)")
        for k, r in summary["groups"].items():
            print(f"  {k:12s} {g0} {' '.join(f'{v:.3f}' for v in r[g0])} | {g1} {' '.join(f'{v:.3f}' for v in r[g1])}"
                  f" | {r['diff']:+.3f} [{r['diff'] - r['half']:+.3f}, {r['diff'] + r['half']:+.3f}] (df {r['df']:.1f})")
    summary.update(command=command_line(argv, __file__),
                   weights=a.weights, seeds=a.seeds, seconds=a.seconds, version=__version__, torch=torch.__version__,
                   checkpoints={lab: ck or "bundled" for lab, ck in a.model})
    store_result(a.out, summary, start, argv, __file__)
    print(f"\nwrote {a.out}")


if __name__ == "__main__":
    sys.exit(main())
