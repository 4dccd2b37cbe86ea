"""How long the documented demo command takes, start-up included, and where the time goes.

    python benchmarks/perf/bench_cli.py [--repeats 3] [--seconds 20] [--stages-only | --no-stages] [--compare DIR] [--threads 1,2]
    python benchmarks/perf/bench_cli.py --full-attention --repeats 8

1. End to end: `longdancediff dance --seconds 20 --out <tmp>/d --format npz --quiet`, as a user runs it, in a fresh
   process each time. *cold*: the first run after installing, with an empty feature cache (`LONGDANCEDIFF_CACHE`)
   and an empty numba cache (`NUMBA_CACHE_DIR`); *warm*: the same command again with those caches kept;
   *no cache*: `--no-cache`, the music features computed afresh (numba's caches as installed: warm on a machine
   that has run librosa's beat tracker before). Wall clock and CPU time
   (user + system of the child) per run, mean and 95 % interval (Student t) over the repeats. `--compare DIR` runs
   the same command from another checkout (PYTHONPATH=DIR) in the same loop, e.g. the version before a change.
2. Stages: the steps of `cmd_dance` timed one by one in a fresh process (imports, loading the checkpoint, the music
   features from the cache, the dance itself, writing the file).
3. `--threads N[,M...]`, run instead of 1 and 2: warm runs with `--threads auto` and with `--threads N`, in
   `--repeats` pairs whose order alternates; wall clock and CPU time, each as the mean paired difference with its
   95 % interval. A shared machine's speed drifts over minutes; pairs run back to back cancel most of that drift.
4. `--full-attention`, run instead of 1 and 2: warm runs with the bundled model (the demo preset, attention='prefix')
   and with the full-attention demo model (`benchmarks/models/demo_full.pt`, the same recipe with attention='full'),
   in `--repeats` pairs whose order alternates: what prefix attention saves in the documented command.

Wall-clock figures depend on how busy the machine is; the script prints the load average before and after.
"""
import argparse, json, os, subprocess, sys, tempfile, time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # benchmarks/: bench_common, the shared helpers
from bench_common import DEMO_FULL, machine
from longdancediff.cli import physical_cores, _auto_threads

STAGES = r"""
import json, sys, time
t0 = t = time.perf_counter(); c = time.process_time(); out = {}
def lap(name):
    global t, c
    now, cpu = time.perf_counter(), time.process_time(); out[name] = (now - t, cpu - c); t, c = now, cpu
import longdancediff.cli as cli; lap("import cli (torch-free)")
import torch; lap("import torch")
import longdancediff.sampling as sampling; lap("import sampling (data, music, model, ...)")
cli._threads("auto"); model = sampling.load_dance_model(cli.bundled_checkpoint()); lap("load the checkpoint")
music = cli.need("music", "music features")
cache = [music.user_cache_dir(), cli._asset(cli.DEMO_FEATURES)]
F, _ = sampling._load_music(cli.bundled_music(), model.config, cache_dir=cache, seconds=SECONDS); lap("music features")
dance = sampling.generate(model, F, seconds=SECONDS, seed=0); lap("dance (generate)")
dance.save(OUT); lap("write npz")
out["total"] = (time.perf_counter() - t0, time.process_time())
out["heavy modules"] = sorted(m for m in ("librosa.core.pitch", "numba", "matplotlib", "torch._dynamo", "sympy",
                                          "scipy.signal", "longdancediff.hpss") if m in sys.modules)
print(json.dumps(out))
"""


def interval(xs):
    "Mean and the half-width of its 95 % t interval (`evaluate.mean_interval`)."
    from longdancediff.evaluate import mean_interval
    return mean_interval(xs)


def run(cmd, env, cwd):
    "(wall s, CPU s of the child, its stdout); the child runs in `cwd`, so that `python -c` imports the package from PYTHONPATH."
    r0 = os.times()
    t = time.perf_counter()
    p = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=cwd)
    wall = time.perf_counter() - t
    r1 = os.times()
    if p.returncode: sys.exit(f"failed ({p.returncode}): {' '.join(cmd)}\n{p.stderr[-2000:]}")
    return wall, (r1.children_user - r0.children_user) + (r1.children_system - r0.children_system), p.stdout


def show(name, walls, cpus):
    (w, dw), (c, dc) = interval(walls), interval(cpus)
    print(f"  {name:10s} wall {w:6.2f} s +- {dw:4.2f}   cpu {c:6.2f} s +- {dc:4.2f}   "
          f"(n={len(walls)}: {', '.join(f'{x:.2f}' for x in walls)})")


def dance_command(args) -> tuple[list[str], list[str]]:
    "The interpreter running our CLI, and the documented `dance` command's options (no --out)."
    exe = [sys.executable, "-c", "import sys; from longdancediff.cli import main; sys.exit(main())"]
    return exe, ["dance", "--seconds", str(args.seconds), "--format", "npz", "--quiet", "--overwrite"]


def end_to_end(args, tmp: Path):
    exe, dance = dance_command(args)
    # (name, extra options, other checkout, caches): "fresh" = empty feature and numba caches of this repeat,
    # "again" = the ones the run before left, "installed" = numba's caches as installed (warm on a used machine)
    runs = [("cold", [], None, "fresh"), ("warm", [], None, "again"), ("no cache", ["--no-cache"], None, "installed")]
    if args.compare: runs += [("other cold", [], args.compare, "fresh"), ("other warm", [], args.compare, "again")]
    res = {name: ([], []) for name, *_ in runs}
    compiled = {}
    for i in range(args.repeats):             # interleaved, so that every variant sees the same load
        for k, (name, extra, tree, caches) in enumerate(runs):
            env = dict(os.environ)
            if caches != "installed":
                d = tmp / f"caches{i}-{k if caches == 'fresh' else k - 1}"
                env.update(LONGDANCEDIFF_CACHE=str(d / "features"), NUMBA_CACHE_DIR=str(d / "numba"))
            else: env.update(LONGDANCEDIFF_CACHE=str(tmp / "unused"))
            if tree is not None: env["PYTHONPATH"] = str(Path(tree).resolve())
            w, c, _ = run(exe + dance + ["--out", str(tmp / "d")] + extra, env, tmp)
            res[name][0].append(w); res[name][1].append(c)
            if caches == "fresh": compiled[name] = len(list((d / "numba").rglob("*.nbi")))
    print(f"end to end: longdancediff {' '.join(dance)} (fresh process each run)"
          + (f"; 'other' = the package at {args.compare}" if args.compare else ""))
    for name, (w, c) in res.items(): show(name, w, c)
    print("  numba functions compiled by a cold run: " + ", ".join(f"{k} {v}" for k, v in compiled.items()))


def alternating_pairs(cmd: list[str], env: dict, tmp: Path, a: tuple, b: tuple, repeats: int):
    """Runs of `cmd` with the extra options of variant `a` = (name, options) and of `b`, in `repeats` pairs whose order
    alternates (so that neither always runs first, or always after the other); prints each variant's wall and CPU
    time and the mean paired difference a - b with its 95 % interval."""
    (na, oa), (nb, ob) = a, b
    walls, cpus = {na: [], nb: []}, {na: [], nb: []}
    for i in range(repeats):
        for name, opts in ((a, b) if i % 2 == 0 else (b, a)):
            w, c, _ = run(cmd + opts, env, tmp)
            walls[name].append(w); cpus[name].append(c)
    for what, xs in (("wall", walls), ("cpu", cpus)):
        (ma, ha), (mb, hb) = interval(xs[na]), interval(xs[nb])
        d, hw = interval([x - y for x, y in zip(xs[na], xs[nb])])
        print(f"  {what:4s} {na} {ma:6.2f} s +- {ha:.2f}, {nb} {mb:6.2f} s +- {hb:.2f}; {na} minus {nb}: {d:+.2f} s +- {hw:.2f}   "
              f"({na}: {', '.join(f'{x:.2f}' for x in xs[na])}; {nb}: {', '.join(f'{x:.2f}' for x in xs[nb])})")


def paired_threads(args, tmp: Path):
    "`--threads N` against `--threads auto`, warm caches, in alternating pairs (`alternating_pairs`)."
    exe, dance = dance_command(args)
    dance = dance + ["--out", str(tmp / "d")]
    env = dict(os.environ, LONGDANCEDIFF_CACHE=str(tmp / "features-pairs"))
    env.pop("OMP_NUM_THREADS", None)          # it would stop `auto` from choosing
    run(exe + dance, env, tmp)                # fills the feature cache
    print(f"paired: warm runs of longdancediff {' '.join(dance[:-2])}, --threads auto (= {_auto_threads()}) against "
          f"--threads N, {args.repeats} pairs, the order alternating")
    for n in args.threads:
        alternating_pairs(exe + dance, env, tmp, ("auto", ["--threads", "auto"]), (f"--threads {n}", ["--threads", str(n)]),
                          args.repeats)


def paired_full(args, tmp: Path):
    "The bundled (prefix-attention) model against the full-attention demo model, warm caches, in alternating pairs."
    exe, dance = dance_command(args)
    dance = dance + ["--out", str(tmp / "d")]
    env = dict(os.environ, LONGDANCEDIFF_CACHE=str(tmp / "features-pairs"))
    run(exe + dance, env, tmp)                # fills the feature cache
    print(f"paired: warm runs of longdancediff {' '.join(dance[:-2])}, the bundled model against the full-attention "
          f"demo model ({DEMO_FULL.name}), {args.repeats} pairs, the order alternating")
    alternating_pairs(exe + dance, env, tmp, ("full", ["--checkpoint", str(DEMO_FULL)]), ("bundled", []), args.repeats)


def stages(args, tmp: Path):
    code = STAGES.replace("SECONDS", repr(args.seconds)).replace("OUT", repr(str(tmp / "s.npz")))
    env = dict(os.environ, LONGDANCEDIFF_CACHE=str(tmp / "features-stages"))
    rows = [json.loads(run([sys.executable, "-c", code], env, tmp)[2].strip().splitlines()[-1]) for _ in range(args.repeats)]
    print("stages of the dance command (fresh process each run, feature cache as a user's first run):")
    for k in rows[0]:
        if k == "heavy modules": continue
        (m, d), (cm, cd) = interval([r[k][0] for r in rows]), interval([r[k][1] for r in rows])
        print(f"  {k:42s} wall {m:6.2f} s +- {d:4.2f}   cpu {cm:6.2f} s +- {cd:4.2f}")
    print(f"  heavy modules imported: {', '.join(rows[0]['heavy modules']) or 'none'}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--stages-only", action="store_true")
    ap.add_argument("--no-stages", action="store_true")
    ap.add_argument("--threads", type=lambda s: [int(x) for x in s.split(",")], default=[], metavar="N,M",
                    help="instead: warm runs with --threads N (then M, ...) paired with warm runs with --threads auto")
    ap.add_argument("--full-attention", action="store_true", help="paired runs: the bundled model (attention='prefix') "
                    "against the full-attention demo model, benchmarks/models/demo_full.pt")
    ap.add_argument("--compare", metavar="DIR", help="also time the package in DIR (a checkout of another version), interleaved")
    args = ap.parse_args()
    print(f"machine: {machine()}; physical cores: {physical_cores() or 'unknown'}, --threads auto: {_auto_threads()}")
    with tempfile.TemporaryDirectory() as d:
        if args.threads: paired_threads(args, Path(d))
        elif args.full_attention: paired_full(args, Path(d))
        else:
            if not args.stages_only: end_to_end(args, Path(d))
            if not args.no_stages: stages(args, Path(d))
    print(f"load average after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
