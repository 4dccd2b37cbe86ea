"""What the benchmarks share: one description of the machine they ran on, the version of the code they ran
(`code_version`), and the stored model several of them study.

Every benchmark prints `machine()` before its figures, so that a figure copied from its output keeps the CPU, the
versions and the threads it was measured with. The speed suite lives in `perf/`, the studies in `experiments/`; run
one from the repository root as `python benchmarks/perf/NAME.py` or `python benchmarks/experiments/NAME.py`. Each
script puts this folder on the import path before it imports this module, which adds both folders, so a script may
use the other folder's helpers (the studies of motion use `bench_sampling`'s).

A benchmark that stores its result in `benchmarks/results/` takes `run_start()` as it begins and writes through
`store_result`, which adds `meta`: the command, the commit, the package's fingerprint and version, the machine and the
dates. `result_status(path)` says whether a stored result was measured on the package as it is now, in one line for
the docs; `python benchmarks/bench_common.py` lists every stored result that way.
"""
import os
import platform
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
PERF, EXPERIMENTS = HERE / "perf", HERE / "experiments"   # the speed suite; the studies
for _folder in (PERF, EXPERIMENTS):
    if str(_folder) not in sys.path: sys.path.append(str(_folder))
DEMO_FULL = HERE / "models" / "demo_full.pt"      # the demo recipe trained with attention='full' (the bundled model: 'prefix')
DEMO_FULL_NAME = "benchmarks/models/demo_full.pt"  # the same file as result files and messages name it
BF16_FLAGS = ("amx_bf16", "avx512_bf16")           # the CPU instructions that compute in bfloat16 (AMX tiles, AVX512-BF16)


def cpu_info(cpuinfo: str | Path = "/proc/cpuinfo") -> tuple[str, list[str]]:
    "(the CPU's model name, its bfloat16 instruction sets) from `cpuinfo`; what `platform` knows, and [], without one."
    name, flags = None, None
    try:
        for line in Path(cpuinfo).read_text().splitlines():
            key = line.split(":", 1)[0].strip()
            if key == "model name" and name is None: name = line.split(":", 1)[1].strip()
            if key == "flags" and flags is None: flags = line.split(":", 1)[1].split()
            if name is not None and flags is not None: break
    except OSError: pass
    name = name or platform.processor() or platform.machine() or "unknown CPU"
    return name, [f for f in BF16_FLAGS if f in (flags or ())]


def cpu_name() -> str: return cpu_info()[0]
def cpu_bf16_flags() -> list[str]: return cpu_info()[1]


def machine(*modules) -> str:
    """One line: the CPU, its logical and usable CPUs, its bfloat16 units, Python, torch and the versions of `modules`
    (imported modules with a `__version__`), torch's threads (and OMP_NUM_THREADS where set) and the load average."""
    import torch
    cpu, bf16 = cpu_info()
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    versions = [f"python {platform.python_version()}", f"torch {torch.__version__}",
                *(f"{m.__name__} {getattr(m, '__version__', '?')}" for m in modules)]
    omp = f" (OMP_NUM_THREADS={os.environ['OMP_NUM_THREADS']})" if "OMP_NUM_THREADS" in os.environ else ""
    load = f"; load average {os.getloadavg()[0]:.1f}" if hasattr(os, "getloadavg") else ""
    return (f"{cpu}; {os.cpu_count()} logical CPUs ({usable} usable); bf16 units: {', '.join(bf16) or 'none'}; "
            f"{', '.join(versions)}; {torch.get_num_threads()} torch thread(s){omp}{load}")


def code_version():
    "The package version and, in a git checkout, the commit and whether the tree had local changes."
    import subprocess
    import longdancediff
    out = dict(version=getattr(longdancediff, "__version__", "?"))
    here = HERE.parent
    try:
        out["commit"] = subprocess.run(["git", "-C", str(here), "rev-parse", "HEAD"], capture_output=True, text=True,
                                       timeout=10, check=True).stdout.strip()
        out["dirty"] = bool(subprocess.run(["git", "-C", str(here), "status", "--porcelain", "--untracked-files=no"],
                                           capture_output=True, text=True, timeout=10).stdout.strip())
    except (OSError, subprocess.SubprocessError): pass
    return out


# ------------------------------------------------------------------------------------------------ stored results
# A stored result is a JSON object: the script's own fields, and `meta`, written by `store_result` alone: the command,
# the commit (and the files that differed from it), the package's fingerprint and version, the machine and the dates.
# The fingerprint is taken when the run begins (`run_start`), since the tree may change during a long run;
# `result_status` compares it with the package as it is now.
ROOT = HERE.parent
PACKAGE = ROOT / "longdancediff"
RESULTS = HERE / "results"
FRESH, EARLIER, UNKNOWN = "fresh", "earlier", "unknown"


def in_package(rel: str) -> bool:
    "Whether `rel` (a path inside the package folder, '/'-separated) counts for the fingerprint: code and assets."
    if rel.startswith("assets/"): return "__pycache__" not in rel
    return "/" not in rel and rel.endswith(".py") and rel != "_modidx.py"   # the index nbdev writes is no code


def _digest(items) -> str:
    "sha256 over (name, bytes) pairs in name order: a name and a length before every file's bytes."
    import hashlib
    h = hashlib.sha256()
    for name, data in sorted(items):
        h.update(f"{name}\0{len(data)}\0".encode()); h.update(data)
    return h.hexdigest()


def fingerprint(package: str | Path = PACKAGE) -> str:
    "The package's fingerprint: sha256 over its `*.py` (not `_modidx.py`) and its `assets/` (the bundled model too)."
    package = Path(package)
    if not (package / "__init__.py").is_file(): raise FileNotFoundError(f"{package}: not a package folder (no __init__.py)")
    files = [p for p in package.rglob("*") if p.is_file() and in_package(p.relative_to(package).as_posix())]
    return _digest((p.relative_to(package).as_posix(), p.read_bytes()) for p in files)


def _git(*args, root=ROOT, data: bytes | None = None) -> bytes | None:
    "What `git args` prints in `root`, or None where git or the repository is missing or refuses."
    import subprocess
    try:
        r = subprocess.run(["git", "-C", str(root), *args], input=data, capture_output=True, timeout=60)
    except (OSError, subprocess.SubprocessError): return None
    return r.stdout if r.returncode == 0 else None


def fingerprint_at(commit: str, root: str | Path = ROOT) -> str | None:
    "The fingerprint of the package as `commit` stored it (`fingerprint`'s files), or None where git cannot tell."
    names = _git("ls-tree", "-r", "--name-only", commit, "--", "longdancediff/", root=root)
    if names is None: return None
    rels = [n[len("longdancediff/"):] for n in names.decode().splitlines()]
    rels = [r for r in rels if in_package(r)]
    out = _git("cat-file", "--batch", root=root, data="".join(f"{commit}:longdancediff/{r}\n" for r in rels).encode())
    if out is None or not rels: return None
    items, pos = [], 0
    for r in rels:                                        # each answer: "<sha> blob <size>\n<bytes>\n"
        head_end = out.index(b"\n", pos)
        size = int(out[pos:head_end].split()[2])
        items.append((r, out[head_end + 1:head_end + 1 + size]))
        pos = head_end + 2 + size
    return _digest(items)


def _now() -> str:
    from datetime import datetime, timezone
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


def run_start(*modules, root: str | Path = ROOT) -> dict:
    """What a result says about its code and machine, taken as the run begins: the date, the git commit, whether the
    tracked files differed from it and which, the package's fingerprint and version, and `machine(*modules)`."""
    import longdancediff
    package = Path(root) / "longdancediff"
    commit = _git("rev-parse", "HEAD", root=root)
    status = _git("status", "--porcelain", "--untracked-files=no", root=root)
    dirty_files = sorted(line[3:] for line in status.decode().splitlines()) if status is not None else None
    return dict(started=_now(), commit=commit.decode().strip() if commit else None,
                dirty=None if dirty_files is None else bool(dirty_files), dirty_files=dirty_files,
                fingerprint=fingerprint(package), version=getattr(longdancediff, "__version__", "?"),
                machine=machine(*modules))


def command_line(argv=None, script: str | Path | None = None) -> str:
    "The command as typed from the repository root: `python SCRIPT ARGS` (the script relative to the root when inside it)."
    import shlex
    import sys
    argv = sys.argv[1:] if argv is None else list(argv)
    script = Path(script or sys.argv[0]).resolve()
    try: script = script.relative_to(ROOT)
    except ValueError: pass
    return " ".join(["python", shlex.quote(str(script)), *map(shlex.quote, map(str, argv))])


def store_result(path: str | Path, results: dict, start: dict | None, argv=None, script=None, **extra) -> Path:
    """Write `results` (a dict: the script's own fields, kept as they are) to the JSON file `path` atomically, with
    `meta`: `start` (from `run_start` as the run began), the command line (`argv`, `script`: see `command_line`), the
    end date and `extra`. With `start=None` the results are a new reading of a stored measurement: the `meta` they
    carry stays, and records the rewrite. Returns `path`."""
    import json
    from longdancediff.files import atomic_path
    if not isinstance(results, dict): raise TypeError(f"{path}: results must be a dict, not {type(results).__name__}")
    cmd = command_line(argv, script)
    if start is None:
        meta = dict(results.get("meta") or {}, rewritten=dict(command=cmd, date=_now(), **extra))
    else:
        missing = {"started", "commit", "fingerprint", "version", "machine"} - set(start)
        if missing: raise ValueError(f"{path}: start lacks {sorted(missing)}; take it with run_start() as the run begins")
        meta = dict(command=cmd, **start, finished=_now(), **extra)
    text = json.dumps({**results, "meta": meta}, indent=1) + "\n"
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp: Path(tmp).write_text(text)
    return path


def _short(commit) -> str: return str(commit)[:7] if commit else "no commit"


def result_state(path: str | Path, current: str | None = None, root: str | Path = ROOT) -> tuple[str, str]:
    """(state, label) of the stored result `path` against the package of fingerprint `current` (default: the package
    now): FRESH, EARLIER or UNKNOWN, and a line for the docs. A result written before results had `meta` is judged by
    the commit it recorded (`code.commit`) where that commit had no local changes; otherwise it is UNKNOWN."""
    import json
    try: data = json.loads(Path(path).read_text())
    except (OSError, ValueError) as e: raise ValueError(f"{path}: not a readable JSON result ({e})") from None
    if not isinstance(data, dict): raise ValueError(f"{path}: a stored result is a JSON object, not {type(data).__name__}")
    current = current or fingerprint(Path(root) / "longdancediff")
    meta = data.get("meta") if isinstance(data.get("meta"), dict) else {}
    if meta.get("fingerprint"):
        fp, version, date = meta["fingerprint"], meta.get("version"), str(meta.get("started") or "")[:10]
        files = meta.get("dirty_files")
        changed = meta.get("dirty") if files is None else any(
            f.startswith("longdancediff/") and in_package(f[len("longdancediff/"):]) for f in files)
    else:
        code = data.get("code") if isinstance(data.get("code"), dict) else {}
        commit, version, date = code.get("commit"), code.get("version"), str(data.get("date") or "")[:10]
        if not commit: return UNKNOWN, "measured before results recorded their package version"
        if code.get("dirty") is not False:
            return UNKNOWN, "measured before results recorded their package version (with local changes)"
        fp, changed = fingerprint_at(commit, root), False
        if fp is None: return UNKNOWN, "measured before results recorded their package version (not in this repository)"
    # the docs name the version and the date; the commit stays in the result file (`meta.commit`, `code.commit`)
    where = ", ".join(str(x) for x in (f"version {version}" if version else None, date) if x)
    where += " with local changes to the package" if changed else ""
    where = f" ({where})" if where else ""
    if fp == current: return FRESH, f"measured on this version of the package{where}"
    return EARLIER, f"measured with an earlier version of the package{where}"


def result_status(path: str | Path, current: str | None = None, root: str | Path = ROOT) -> tuple[bool, str]:
    "(whether `path` was measured on the package as it is now, its one-line label for the docs): see `result_state`."
    state, label = result_state(path, current, root)
    return state == FRESH, label


def load_result(path: str | Path, show: bool = True) -> dict:
    "The stored result `path` (a dict); with `show`, its name and `result_status` label printed first, for the docs."
    import json
    if show:
        try: name = Path(path).resolve().relative_to(RESULTS).as_posix()
        except ValueError: name = Path(path).name
        print(f"{name}: {result_status(path)[1]}")
    return json.loads(Path(path).read_text())


def result_table(results: str | Path = RESULTS, root: str | Path = ROOT) -> list[tuple[str, str, str]]:
    "(path relative to `results`, state, label) of every JSON result under `results`, in path order."
    current = fingerprint(Path(root) / "longdancediff")
    return [(p.relative_to(results).as_posix(), *result_state(p, current, root))
            for p in sorted(Path(results).rglob("*.json"))]


if __name__ == "__main__":              # python benchmarks/bench_common.py: the stored results and what they were measured on
    table = result_table()
    for rel, state, label in table: print(f"{rel:40s} {state:8s} {label}")
    print(", ".join(f"{sum(s == k for _, s, _ in table)} {k}" for k in (FRESH, EARLIER, UNKNOWN)))
