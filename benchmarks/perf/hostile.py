"""Run the hostile-input catalogue (tests/hostile_cases.py) and print how the command and the API behaved, per class.

    python benchmarks/perf/hostile.py                 # every case, the benchmark-only variants too
    python benchmarks/perf/hostile.py --only resources,messages --child-all --keep /tmp/hostile

Columns: class | tried | behaved | misbehaved | peak RSS (child processes) | time; then each misbehaving case with why.
Cases of class `resources` always run in a child process (its peak memory is what is measured); `--child-all` runs
every command-line case in one, which is slower but measures memory everywhere. Exits 0 whatever the cases did.
"""
from __future__ import annotations
import argparse, os, shutil, sys, tempfile, time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests"))
import hostile_cases as H
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # benchmarks/: bench_common, the shared helpers
from bench_common import machine


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default="", help="comma-separated classes or case names (substring match)")
    ap.add_argument("--child-all", action="store_true", help="run every command-line case in a child process")
    ap.add_argument("--no-variants", action="store_true", help="leave out the benchmark-only variants")
    ap.add_argument("--keep", help="directory for the world and the case directories (default: a temporary one)")
    args = ap.parse_args(argv)
    root = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="ldd-hostile-"))
    want = [s for s in args.only.split(",") if s]
    cases = [c for c in H.selected(include_bench=not args.no_variants)
             if not want or any(s == c.cls or s in c.name for s in want)]
    t0 = time.perf_counter()
    os.environ["LDD_CACHE"] = str(root / "world" / "cache")
    world = H.build_world(root / "world")
    print(f"machine: {machine()}")
    print(f"world built in {time.perf_counter() - t0:.1f} s; a normal `dance` child peaks at {world.baseline_rss_mb:.0f} MB "
          f"and a normal `train` child at {world.baseline_train_rss_mb:.0f} MB (limits per case {H.rss_limit(world):.0f} "
          f"and {H.rss_limit(world, ['train']):.0f} MB, and {H.MAX_SECONDS:g} s of CPU)\n")
    rows, bad = {}, []
    for i, c in enumerate(cases):
        d = root / "cases" / c.id
        shutil.rmtree(d, ignore_errors=True)
        try:
            spec, r = H.run_case(c, world, d, child=True if (args.child_all and c.cls != "api") else None)
            problems = [] if spec.skip else H.judge(spec, r, world)
        except Exception as e:
            spec, r, problems = H.Spec(), H.Result(), [f"the case itself failed: {type(e).__name__}: {e}"]
        row = rows.setdefault(c.cls, dict(tried=0, behaved=0, skipped=0, bad=[], rss=0.0, wall=0.0))
        if spec.skip: row["skipped"] += 1; continue
        row["tried"] += 1; row["wall"] += r.wall; row["cpu"] = row.get("cpu", 0.0) + r.cpu
        if r.rss_mb: row["rss"] = max(row["rss"], r.rss_mb)
        if problems: row["bad"].append(c.name); bad.append((c, problems, r))
        else: row["behaved"] += 1
        print(f"[{i + 1}/{len(cases)}] {c.id}: {'ok' if not problems else 'MISBEHAVED'} ({r.wall:.1f} s wall, {r.cpu:.1f} s CPU"
              + (f", {r.rss_mb:.0f} MB" if r.rss_mb else "") + ")", file=sys.stderr)
    print(f"{'class':40s} | tried | behaved | misbehaved | peak RSS | wall / CPU time")
    print("-" * 86)
    for cls, title in H.CLASSES.items():
        if cls not in rows: continue
        r = rows[cls]
        rss = f"{r['rss']:.0f} MB" if r["rss"] else "in-proc"
        print(f"{title:40s} | {r['tried']:5d} | {r['behaved']:7d} | {len(r['bad']):10d} | {rss:>8s} | {r['wall']:5.1f} / {r.get('cpu', 0.0):5.1f} s"
              + (f" ({r['skipped']} skipped)" if r["skipped"] else ""))
    if bad:
        print("\nmisbehaving cases:")
        for c, problems, r in bad:
            print(f"  {c.id}: {'; '.join(problems)}"[:600])
    tried = sum(r["tried"] for r in rows.values()); behaved = sum(r["behaved"] for r in rows.values())
    print(f"\nsummary: {behaved}/{tried} hostile-input cases behaved, {tried - behaved} misbehaved "
          f"({time.perf_counter() - t0:.0f} s in all)")
    if not args.keep: shutil.rmtree(root, ignore_errors=True)
    return 0


if __name__ == "__main__":
    try: sys.exit(main())
    except SystemExit: raise
    except BaseException as e:                       # a benchmark reports; it does not fail
        print(f"benchmark stopped: {type(e).__name__}: {e}", file=sys.stderr); sys.exit(0)
