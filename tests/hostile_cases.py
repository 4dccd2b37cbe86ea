"""A catalogue of hostile inputs for the `longdancediff` command and its Python API, and the rules every case must obey.

Each case is a small function `build(world, d) -> Spec` that crafts its input inside the empty directory `d` and
returns the command line (or the Python call) plus what must hold afterwards. `run_case` runs it (in this process, or
in a fresh child process whose wall time and peak memory are measured) and `judge` lists what went wrong; an empty
list means the case behaved. `tests/test_hostile.py` runs the catalogue under pytest, `benchmarks/perf/hostile.py` prints
a table of it.

The rules (the hostile-input contract):
- a failure exits 1 (2 for a command-line syntax or option-value error) with exactly one line on stderr that starts
  with "longdancediff", holds no traceback and no "internal error", and names the culprit (file, option or field);
- nothing is written, changed or deleted in the case's directory (no stray temporary files either), unless the case
  says which outputs may change;
- every case finishes within `MAX_SECONDS`; a child process stays within `RSS_GROWTH_MB` of the peak memory of a normal
  run of the same command (`train`, or `dance` for the others) and within `MAX_RSS_OVER_IMPORT_MB` of what importing
  the package and torch takes.

A child's peak memory is its own high-water mark (`VmHWM` in /proc, read while it runs and by the child as it exits).
`ru_maxrss` from `wait4` would not do: Linux carries the forking parent's high-water mark into the child across
`exec`, so every child of a large test process would report the parent's size.
"""
from __future__ import annotations

import contextlib, dataclasses, functools, hashlib, io, json, math, os, pickle, resource, shutil, struct, subprocess, sys, time
import warnings, zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

MAX_SECONDS = 20.0          # every hostile input must be refused (or handled) within this much CPU time (user + sys:
                            # on a busy shared machine wall time says more about the neighbours than about the code)
RSS_GROWTH_MB = 300         # a child may use this much more memory than a normal run of the same command at its peak
MAX_RSS_OVER_IMPORT_MB = 800  # and never this much more than a process that has imported the package and torch
                            # (relative, as torch's CUDA build takes more resident memory at import than its CPU build)
CHILD_AS_HEADROOM = 13 << 28  # address space a child may map beyond what importing the package and torch maps (3.25 GiB):
                            # a runaway allocation cannot hurt the machine. Relative, because torch's CUDA build maps
                            # about 3.3 GB at import where its CPU build maps 0.8 GB
CHILD_KILL_SECONDS = 45     # a child still running after this wall time is killed (and the case fails on time)
CLASSES = {                 # benchmark rows: class id -> title
    "control": "0 control (normal runs)",
    "data_lost": "1 data lost",
    "garbage": "2 garbage with exit 0",
    "resources": "3 unbounded resources",
    "messages": "4 internal errors / unclear messages",
    "api": "5 public API",
}
TRAIN_ARGS = ["--preset", "toy", "--set", "val_every=1000", "--set", "sample_steps=2", "--quiet", "--threads", "1"]


# ---------------------------------------------------------------- what a case returns and what a run gives

@dataclass
class Spec:
    "What to run and what must hold afterwards."
    argv: list | None = None            # the command line after `longdancediff`
    call: Callable | None = None        # or a Python call (class 5): returns a value, or raises
    codes: tuple = (1,)                 # allowed exit codes
    names: tuple = ()                   # the culprit: stderr must contain at least one of these
    must: tuple = ()                    # stderr must contain each of these (a tuple item: any one of its strings)
    writes: tuple = ()                  # paths under the case directory that may appear or change (prefixes)
    env: dict = field(default_factory=dict)   # extra environment variables for the run
    check: Callable | None = None       # check(result) -> list of problems, for what the standard checks miss
    raises: tuple = ()                  # a `call` must raise one of these (empty: it must return)
    skip: str | None = None             # a reason not to run the case here


@dataclass
class Result:
    code: object = None                 # exit code (None for a Python call)
    out: str = ""
    err: str = ""
    wall: float = 0.0
    cpu: float = 0.0                    # CPU seconds (user + sys) of the run
    rss_mb: float | None = None         # peak resident memory of the child process (None when run in this process)
    value: object = None                # what a `call` returned
    exc: BaseException | None = None    # what a `call` raised
    killed: bool = False


@dataclass
class Case:
    cls: str
    name: str
    build: Callable
    child: bool = False                 # run in a child process (its memory and time are measured)
    bench_only: bool = False            # a variant only the benchmark runs

    @property
    def id(self) -> str: return f"{self.cls}-{self.name}"


CASES: list[Case] = []

def case(cls: str, name: str, child: bool = False, bench_only: bool = False):
    "Register a case builder."
    assert cls in CLASSES, cls
    def deco(fn):
        CASES.append(Case(cls, name, fn, child, bench_only)); return fn
    return deco


# ---------------------------------------------------------------- the shared world: a tiny model, song, data, run

@dataclass
class World:
    root: Path
    ck: Path            # an untrained toy-preset checkpoint (2 DDIM steps, music dropout so guidance is allowed)
    song: Path          # a 3 s synthesized song
    toy: Path           # a toy dataset (6 dances of 3 s: one music each for train, val and test), made by the command
    toy2: Path          # another toy dataset (another seed)
    run: Path           # a run trained 2 steps on `toy`
    dance_npz: Path     # a 2 s dance in our format
    dance_pkl: Path     # the same in the AIST++ format
    pred: Path          # a directory of "generated" dances for evaluate (copies of the toy motions)
    cache: Path         # $LDD_CACHE for every run
    baseline_rss_mb: float | None = None        # peak memory of a normal `dance` child
    baseline_train_rss_mb: float | None = None  # and of a normal `train` child (one step on `toy`)

    def env(self) -> dict:
        return {"LDD_CACHE": str(self.cache)}


def _quiet_main(argv: list[str]):
    from longdancediff.cli import main
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        code = main(argv)
    if code != 0: raise RuntimeError(f"setting up the world: longdancediff {' '.join(argv)} failed: {err.getvalue()}")


def build_world(root, measure_baseline: bool = True) -> World:
    "Make (once) everything the cases start from under `root`."
    root = Path(root); root.mkdir(parents=True, exist_ok=True)
    cache = root / "cache"; cache.mkdir(exist_ok=True)
    os.environ["LDD_CACHE"] = str(cache)
    import torch
    from longdancediff.model import Config, Denoiser
    from longdancediff.data import Normalizer
    from longdancediff.checkpoints import save_checkpoint, RunNormalizer
    from longdancediff.music import write_wav
    from longdancediff.toy_music import synth_music
    from longdancediff.dance import Dance
    from longdancediff.sampling import idle_motion
    torch.manual_seed(0)
    c = Config.from_preset("toy", sample_steps=2, cond_drop_prob=0.1)    # trained-with-dropout config: guidance is allowed
    norm = RunNormalizer(Normalizer(np.zeros(c.motion_dim), np.ones(c.motion_dim)),
                         Normalizer(np.zeros(c.music_dim), np.ones(c.music_dim)))
    ck = root / "tiny.pt"
    if not ck.exists():
        save_checkpoint(ck, {"config": c.to_dict(), "step": 0, "model": Denoiser(c).state_dict(), "ema": None,
                             "mi": None, "optimizer": None, "normalizer": norm.state_dict()})
    song = root / "song.wav"
    if not song.exists():
        audio, sr, _ = synth_music(120, 3.0, seed=0)
        write_wav(song, audio, sr)
    toy, toy2 = root / "toy", root / "toy2"
    for d, seed in ((toy, 0), (toy2, 1)):
        if not (d / "toy_info.json").exists():
            _quiet_main(["make-toy-data", str(d), "--n", "6", "--seconds", "3", "--seed", str(seed), "--quiet"])
    run = root / "run"
    if not (run / "checkpoint.pt").exists():
        _quiet_main(["train", "--data", str(toy), "--out", str(run), "--steps", "2", *TRAIN_ARGS])
    dance = Dance(idle_motion(120).poses, idle_motion(120).trans, fps=60.0)
    dance_npz, dance_pkl = root / "dance.npz", root / "dance.pkl"
    if not dance_npz.exists(): dance.save(dance_npz)
    if not dance_pkl.exists(): dance.save(dance_pkl)
    pred = root / "pred"
    if not pred.exists():
        tmp = root / "pred-tmp"; shutil.rmtree(tmp, ignore_errors=True); tmp.mkdir()
        for f in sorted((toy / "motions").glob("*.pkl")): shutil.copy(f, tmp / f.name)
        tmp.rename(pred)
    w = World(root, ck, song, toy, toy2, run, dance_npz, dance_pkl, pred, cache)
    if measure_baseline:
        bfile = root / "baseline.json"
        known = json.loads(bfile.read_text()) if bfile.exists() else {}
        if "train_rss_mb" not in known:
            normal = {"dance": lambda d: dance_argv(w, d), "train": lambda d: train_argv(w.toy, d / "run", "--steps", 1)}
            for name, argv in normal.items():
                d = root / f"baseline-{name}"; shutil.rmtree(d, ignore_errors=True); d.mkdir()
                r = run_child(argv(d), d, w.env())
                if r.code != 0: raise RuntimeError(f"the baseline {name} run failed: {r.err}")
                known[f"{'' if name == 'dance' else name + '_'}rss_mb"] = r.rss_mb
            bfile.write_text(json.dumps(known))
        w.baseline_rss_mb, w.baseline_train_rss_mb = known["rss_mb"], known["train_rss_mb"]
    return w


# ---------------------------------------------------------------- command lines

def dance_argv(w: World, d: Path, *extra, out: str = "d", fmt: str = "npz") -> list[str]:
    return ["dance", "--checkpoint", str(w.ck), "--music", str(w.song), "--seconds", "1", "--out", str(d / out),
            "--format", fmt, "--quiet", "--threads", "1", *map(str, extra)]

def eval_argv(w: World, d: Path, *extra, pred: Path | None = None, out: str = "metrics.json") -> list[str]:
    return ["evaluate", "--pred", str(pred or w.pred), "--gt", str(w.toy / "motions"), "--seconds", "2", "--allow-short",
            "--norm-eps", "1e-3", "--quiet", "--out", str(d / out), *map(str, extra)]

def train_argv(data: Path, out: Path, *extra) -> list[str]:
    return ["train", "--data", str(data), "--out", str(out), *TRAIN_ARGS, *map(str, extra)]

def render_argv(src: Path, out: Path, *extra) -> list[str]:
    return ["render", str(src), "--out", str(out), "--quiet", *map(str, extra)]


# ---------------------------------------------------------------- crafted files

def npy_header(shape, descr: str = "<f4") -> bytes:
    "A version-1.0 .npy header (magic, length, dict) declaring `shape` of `descr`, with no data after it."
    d = repr({"descr": descr, "fortran_order": False, "shape": tuple(shape)}).encode("latin1")
    pad = 64 - (10 + len(d) + 1) % 64
    d = d + b" " * pad + b"\n"
    return b"\x93NUMPY\x01\x00" + struct.pack("<H", len(d)) + d

def write_npz_members(path: Path, members: dict) -> Path:
    "An .npz (stored, not compressed) whose members are the given raw .npy bytes."
    with zipfile.ZipFile(path, "w", zipfile.ZIP_STORED) as z:
        for k, b in members.items(): z.writestr(k + ".npy", b)
    return path

def wav_bytes(frames: int, data: bytes, sr: int = 22050, channels: int = 1, bits: int = 16) -> bytes:
    "A PCM WAV whose header declares `frames` frames (sizes wrap at 32 bits) followed by `data`."
    block = channels * bits // 8
    size = min(frames * block, 0xFFFFFFFF - 36)
    return (b"RIFF" + struct.pack("<I", 36 + size) + b"WAVE" + b"fmt " + struct.pack("<IHHIIHH", 16, 1, channels, sr % 2**32,
            (sr * block) % 2**32, block, bits) + b"data" + struct.pack("<I", size) + data)

class _Reconstruct:
    "Pickles as a numpy array whose state declares `shape` of float64 but carries `data`."
    def __init__(self, shape, data=b""): self.shape, self.data = shape, data
    def __reduce__(self):
        try: from numpy._core.multiarray import _reconstruct
        except ImportError: from numpy.core.multiarray import _reconstruct
        return (_reconstruct, (np.ndarray, (0,), b"b"), (1, self.shape, np.dtype("<f8"), False, self.data))

class _System:
    "Pickles as a call of os.system(cmd)."
    def __init__(self, cmd): self.cmd = cmd
    def __reduce__(self): return (os.system, (self.cmd,))

def write_checkpoint(path: Path, w: World, **config_changes) -> Path:
    "A checkpoint with the tiny model's weights whose config is changed (without building the model it describes)."
    import torch
    ck = torch.load(w.ck, map_location="cpu", weights_only=True)
    ck["config"] = dict(ck["config"], **config_changes)
    torch.save(ck, path)
    return path

def dead_pid() -> int:
    "The id of a process that has just ended."
    p = subprocess.Popen(["true"]); p.wait()
    return p.pid

def copy_run(w: World, d: Path) -> Path:
    run = d / "run"; shutil.copytree(w.run, run)
    return run

def checkpoint_step(path: Path) -> int:
    import torch
    return int(torch.load(path, map_location="cpu", weights_only=True)["step"])


# ---------------------------------------------------------------- snapshots: nothing written, changed or deleted

def snapshot(d: Path) -> dict:
    "Every file and directory under `d` (hidden ones too): relative path -> content digest ('dir' for directories)."
    snap = {}
    for base, dirs, files in os.walk(d):
        for n in dirs:
            p = Path(base, n); snap[str(p.relative_to(d))] = "dir"
        for n in files:
            p = Path(base, n)
            try: snap[str(p.relative_to(d))] = hashlib.sha1(p.read_bytes()).hexdigest() if p.is_file() else "special"
            except OSError: snap[str(p.relative_to(d))] = "unreadable"
    return snap

def _allowed(rel: str, writes) -> bool:
    return any(rel == w or rel.startswith(w.rstrip("/") + "/") for w in writes)

def compare(before: dict, after: dict, writes=()) -> list[str]:
    "What changed between two snapshots, outside the allowed `writes`."
    problems = []
    new = [k for k in after if k not in before and not _allowed(k, writes)]
    gone = [k for k in before if k not in after and not _allowed(k, writes)]
    changed = [k for k in before if k in after and before[k] != after[k] and not _allowed(k, writes)]
    if new: problems.append(f"wrote {len(new)} path(s): {', '.join(sorted(new)[:4])}")
    if gone: problems.append(f"deleted {len(gone)} path(s): {', '.join(sorted(gone)[:4])}")
    if changed: problems.append(f"changed {len(changed)} file(s): {', '.join(sorted(changed)[:4])}")
    return problems

def leftover_temps(d: Path) -> list[str]:
    "Temporary files under `d` that a writer left behind."
    return sorted(str(p.relative_to(d)) for p in Path(d).rglob("*")
                  if p.name.startswith(".ldd-") or ".tmp" in p.name or ".old-" in p.name)


# ---------------------------------------------------------------- running a case

def _show_warnings(ws) -> str:
    return "".join(warnings.formatwarning(x.message, x.category, x.filename, x.lineno, None) for x in ws)

def _default_filters():
    "The warning filters a fresh Python process starts with (deprecations hidden, the rest shown once)."
    warnings.simplefilter("default")
    for cat in (DeprecationWarning, PendingDeprecationWarning, ImportWarning, ResourceWarning):
        warnings.filterwarnings("ignore", category=cat)

@contextlib.contextmanager
def _environ(env: dict, cwd: Path):
    old = {k: os.environ.get(k) for k in env}
    here = os.getcwd()
    os.environ.update({k: str(v) for k, v in env.items()}); os.chdir(cwd)
    try: yield
    finally:
        os.chdir(here)
        for k, v in old.items():
            if v is None: os.environ.pop(k, None)
            else: os.environ[k] = v

def run_in_process(argv: list[str], cwd: Path, env: dict) -> Result:
    "`longdancediff.cli.main(argv)` in this process, its stdout, stderr and warnings captured."
    from longdancediff import cli
    out, err = io.StringIO(), io.StringIO()
    t0, c0 = time.perf_counter(), time.process_time()
    with _environ(env, cwd), warnings.catch_warnings(record=True) as ws, \
            contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        _default_filters()
        try: code = cli.main(list(argv))
        except SystemExit as e: code = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
        except BaseException as e:         # main itself must never raise
            code = f"raised {type(e).__name__}"; err.write(f"(main raised {type(e).__name__}: {e})\n")
    try:
        import matplotlib.pyplot as plt; plt.close("all")
    except Exception: pass
    return Result(code, out.getvalue(), _show_warnings(ws) + err.getvalue(), time.perf_counter() - t0, time.process_time() - c0)

PEAK_ENV = "LDD_HOSTILE_PEAK_FILE"   # where a child writes its own peak memory as it exits
CHILD_CODE = ("import atexit, os, sys\n"
              "def _peak():\n"
              "    with open('/proc/self/status') as s, open(os.environ['" + PEAK_ENV + "'], 'w') as f:\n"
              "        f.write(next(l.split()[1] for l in s if l.startswith('VmHWM')))\n"
              "if os.environ.get('" + PEAK_ENV + "') and os.path.exists('/proc/self/status'): atexit.register(_peak)\n"
              "from longdancediff.cli import main; sys.exit(main(sys.argv[1:]))")

def proc_kb(pid, key: str) -> int | None:
    "A `kB` line of /proc/PID/status (`VmHWM`, `VmPeak`, ...); None where there is no procfs or no such line (a zombie)."
    try:
        with open(f"/proc/{pid}/status") as fh: return next((int(l.split()[1]) for l in fh if l.startswith(key + ":")), None)
    except OSError: return None

@functools.cache
def _after_import() -> tuple[int, int] | None:
    "(VmPeak, VmHWM) in kB of a fresh process after importing the command line and torch; None without procfs."
    if not Path("/proc/self/status").exists(): return None
    code = ("import torch, longdancediff.cli; torch.zeros(1); "
            "print(*(next(l.split()[1] for l in open('/proc/self/status') if l.startswith(k)) for k in ('VmPeak', 'VmHWM')))")
    peak, hwm = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()[-2:]
    return int(peak), int(hwm)

def child_as_limit() -> int:
    "The address-space cap of a child, in bytes: a fresh process's after importing the command line and torch, plus the headroom."
    got = _after_import()
    return ((3 << 28) if got is None else got[0] * 1024) + CHILD_AS_HEADROOM     # no procfs: the CPU build's figure

def import_rss_mb() -> float | None:
    "Peak resident memory of a fresh process that has imported the command line and torch, MB (None without procfs)."
    got = _after_import()
    return None if got is None else got[1] / 1024

def _limit_child(limit: int):
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))

def run_child(argv: list[str], cwd: Path, env: dict, timeout: float = CHILD_KILL_SECONDS) -> Result:
    """The command in a fresh Python process (as the console script runs it): exit code, output, wall time, peak RSS.
    The peak is the child's own (`VmHWM`): polled while it runs and written by the child as it exits, the larger of
    the two; without procfs, `ru_maxrss`, which may be the parent's size."""
    side = Path(cwd) / ".." / f".{Path(cwd).name}"
    peak_file = Path(f"{side}.peak")
    envs = dict(os.environ, **{k: str(v) for k, v in env.items()}, **{PEAK_ENV: str(peak_file)})
    with open(f"{side}.out", "w+") as fo, open(f"{side}.err", "w+") as fe:
        t0 = time.perf_counter()
        p = subprocess.Popen([sys.executable, "-c", CHILD_CODE, *argv], cwd=cwd, env=envs, stdout=fo, stderr=fe,
                             preexec_fn=functools.partial(_limit_child, child_as_limit()))
        killed, polled = False, None
        while True:
            hwm = proc_kb(p.pid, "VmHWM")                      # before reaping: a zombie has no memory lines
            if hwm is not None: polled = max(polled or 0, hwm)
            pid, status, ru = os.wait4(p.pid, os.WNOHANG)
            if pid: break
            if time.perf_counter() - t0 > timeout:
                p.kill(); pid, status, ru = os.wait4(p.pid, 0); killed = True; break
            time.sleep(0.02)
        wall = time.perf_counter() - t0
        p.returncode = os.waitstatus_to_exitcode(status)
        fo.seek(0); fe.seek(0)
        out, err = fo.read(), fe.read()
    for f in (fo.name, fe.name): os.unlink(f)
    reported = int(peak_file.read_text() or 0) if peak_file.exists() else None
    peak_file.unlink(missing_ok=True)
    own = [k for k in (polled, reported) if k is not None]
    rss_mb = max(own) / 1024 if own else ru.ru_maxrss / 1024
    return Result(p.returncode, out, err, wall, ru.ru_utime + ru.ru_stime, rss_mb, killed=killed)

def run_case(c: Case, w: World, d: Path, child: bool | None = None) -> tuple[Spec, Result]:
    "Build case `c` in the empty directory `d`, snapshot it, run it; returns the spec and the result (with `before`)."
    d = Path(d); d.mkdir(parents=True, exist_ok=True)
    spec = c.build(w, d)
    if spec.skip: return spec, Result()
    before = snapshot(d)
    if spec.call is not None:
        t0, c0 = time.perf_counter(), time.process_time()
        with _environ(spec.env, d), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try: r = Result(value=spec.call())
            except BaseException as e: r = Result(exc=e)
        r.wall, r.cpu = time.perf_counter() - t0, time.process_time() - c0
    else:
        env = dict(w.env(), **spec.env)
        r = (run_child if (c.child if child is None else child) else run_in_process)(spec.argv, d, env)
    r.before, r.after, r.dir = before, snapshot(d), d
    return spec, r


# ---------------------------------------------------------------- what must hold

def rss_baseline(w: World, argv: list[str] | None = None) -> float:
    "Peak memory (MB) of a normal run of the command `argv` starts with: `train`'s for train, `dance`'s for the others."
    train = bool(argv) and argv[0] == "train" and w.baseline_train_rss_mb is not None
    return (w.baseline_train_rss_mb if train else w.baseline_rss_mb) or 400.0

def rss_limit(w: World, argv: list[str] | None = None) -> float:
    "The most a child running `argv` may hold resident, MB."
    base = import_rss_mb()
    cap = float("inf") if base is None else base + MAX_RSS_OVER_IMPORT_MB
    return min(cap, rss_baseline(w, argv) + RSS_GROWTH_MB)

def _has(text: str, item) -> bool:
    alts = item if isinstance(item, tuple) else (item,)
    return any(a.lower() in text.lower() for a in alts)

def judge(spec: Spec, r: Result, w: World | None = None) -> list[str]:
    "The ways the run broke the contract (empty: it behaved)."
    if spec.call is not None: return _judge_call(spec, r)
    p = []
    if r.killed: p.append(f"still running after {CHILD_KILL_SECONDS} s (killed)")
    if r.code not in spec.codes: p.append(f"exit {r.code}, expected {' or '.join(map(str, spec.codes))}")
    if r.code != 0:                    # a failure, expected or not, is one clean line
        lines = [l for l in r.err.splitlines() if l.strip()]
        first = lines[0] if lines else ""
        if len(lines) != 1: p.append(f"{len(lines)} lines on stderr, expected 1: {r.err.strip()[-300:]!r}")
        if lines and not first.startswith("longdancediff"): p.append(f"stderr does not start with 'longdancediff': {first[:200]!r}")
        if "Traceback" in r.err: p.append("traceback on stderr")
        if "internal error" in r.err: p.append(f"internal error: {first[:300]!r}")
        if spec.names and not any(_has(r.err, n) for n in spec.names):
            p.append(f"the message names none of {list(spec.names)}: {first[:300]!r}")
        for m in spec.must:
            if not _has(r.err, m): p.append(f"the message lacks {m!r}: {first[:300]!r}")
    if hasattr(r, "before"): p += compare(r.before, r.after, spec.writes)
    if r.cpu > MAX_SECONDS: p.append(f"took {r.cpu:.1f} s of CPU ({r.wall:.1f} s wall; limit {MAX_SECONDS:g} s)")
    if r.rss_mb is not None and w is not None and r.rss_mb > rss_limit(w, spec.argv):
        p.append(f"peak RSS {r.rss_mb:.0f} MB (limit {rss_limit(w, spec.argv):.0f} MB: a normal run of the command "
                 f"{rss_baseline(w, spec.argv):.0f} + {RSS_GROWTH_MB}, at most {MAX_RSS_OVER_IMPORT_MB} over importing torch)")
    if spec.check is not None:
        try: p += spec.check(r)
        except Exception as e: p.append(f"check failed: {type(e).__name__}: {e}")
    return p

def _judge_call(spec: Spec, r: Result) -> list[str]:
    p = []
    if spec.raises:
        if r.exc is None: p.append(f"returned {type(r.value).__name__}, expected {'/'.join(e.__name__ for e in spec.raises)}")
        elif not isinstance(r.exc, spec.raises):
            p.append(f"raised {type(r.exc).__name__}: {str(r.exc)[:200]}, expected {'/'.join(e.__name__ for e in spec.raises)}")
        else:
            for m in spec.must:
                if not _has(str(r.exc), m): p.append(f"the message lacks {m!r}: {str(r.exc)[:200]!r}")
    elif r.exc is not None: p.append(f"raised {type(r.exc).__name__}: {' '.join(str(r.exc).split())[:200]}")
    elif spec.check is not None:
        try: p += spec.check(r)
        except Exception as e: p.append(f"check failed: {type(e).__name__}: {e}")
    if hasattr(r, "before"): p += compare(r.before, r.after, spec.writes)
    if r.cpu > MAX_SECONDS: p.append(f"took {r.cpu:.1f} s of CPU (limit {MAX_SECONDS:g} s)")
    return p


# ================================================================ class 0: control runs (must succeed)

@case("control", "dance_writes_npz_and_pkl")
def _(w, d):
    def check(r):
        from longdancediff.dance import Dance
        x = Dance.load(d / "d.npz")
        return [] if len(x) == 60 and np.isfinite(x.joints).all() else [f"bad dance: {x}"]
    return Spec(dance_argv(w, d, fmt="npz,pkl"), codes=(0,), writes=("d.npz", "d.pkl"), check=check)

@case("control", "dance_in_child", child=True, bench_only=True)
def _(w, d):
    return Spec(dance_argv(w, d), codes=(0,), writes=("d.npz",))

@case("control", "evaluate_writes_metrics")
def _(w, d):
    def check(r):
        res = json.loads((d / "metrics.json").read_text())
        return [] if "generated" in res else ["metrics.json has no 'generated'"]
    return Spec(eval_argv(w, d), codes=(0,), writes=("metrics.json", "metrics.csv"), check=check)

@case("control", "render_png")
def _(w, d):
    return Spec(render_argv(w.dance_npz, d / "strip.png"), codes=(0,), writes=("strip.png",))

@case("control", "skeleton_png")
def _(w, d):
    return Spec(["skeleton", "--out", str(d / "s.png"), "--quiet"], codes=(0,), writes=("s.png",))

@case("control", "dance_guidance_2")
def _(w, d): return Spec(dance_argv(w, d, "--guidance", "2"), codes=(0,), writes=("d.npz",))

@case("control", "dance_bundled_demo_checkpoint")
def _(w, d):
    from importlib.resources import files
    demo = Path(str(files("longdancediff").joinpath("assets/demo.pt")))
    if not demo.is_file(): return Spec(skip="no bundled demo checkpoint")
    return Spec(dance_argv(w, d, "--checkpoint", demo, "--steps", "2"), codes=(0,), writes=("d.npz",))

@case("control", "render_two_minute_aist_pkl_to_bvh")
def _(w, d):
    "A real-sized AIST++ motion (2 min at 60 fps) is within every limit."
    rng = np.random.default_rng(0)
    with open(d / "long.pkl", "wb") as fh:
        pickle.dump({"smpl_poses": rng.normal(0, 0.2, (7200, 72)).astype(np.float32),
                     "smpl_trans": rng.normal(0, 10, (7200, 3)).astype(np.float32),
                     "smpl_scaling": np.array([90.0], np.float32), "smpl_loss": 1.0}, fh, protocol=4)
    return Spec(render_argv(d / "long.pkl", d / "long.bvh"), codes=(0,), writes=("long.bvh",))

@case("control", "missing_music_is_one_line")
def _(w, d):
    return Spec(dance_argv(w, d, "--music", d / "nope.wav"), codes=(1,), names=("nope.wav",))

@case("control", "unknown_option_exits_2")
def _(w, d):
    return Spec(dance_argv(w, d, "--frobnicate"), codes=(2,), names=("--frobnicate",))


# ================================================================ class 1: data lost

def _user_file(p: Path, text: bytes = b"my own precious file\n") -> Path:
    p.parent.mkdir(parents=True, exist_ok=True); p.write_bytes(text); return p

@case("data_lost", "dance_npz_exists")
def _(w, d):
    _user_file(d / "d.npz")
    return Spec(dance_argv(w, d), names=("d.npz",), must=("overwrite",))

@case("data_lost", "dance_pkl_exists_npz_not_written")
def _(w, d):
    _user_file(d / "d.pkl")
    return Spec(dance_argv(w, d, fmt="npz,pkl"), names=("d.pkl",), must=("overwrite",))

@case("data_lost", "dance_batch_second_exists")
def _(w, d):
    _user_file(d / "d_1.npz")
    return Spec(dance_argv(w, d, "--n", 2), names=("d_1.npz",), must=("overwrite",))

@case("data_lost", "dance_overwrite_replaces")
def _(w, d):
    _user_file(d / "d.npz")
    def check(r):
        from longdancediff.dance import Dance
        return [] if len(Dance.load(d / "d.npz")) == 60 else ["d.npz was not replaced by the dance"]
    return Spec(dance_argv(w, d, "--overwrite"), codes=(0,), writes=("d.npz",), check=check)

@case("data_lost", "evaluate_json_exists")
def _(w, d):
    _user_file(d / "metrics.json", b'{"mine": 1}\n')
    return Spec(eval_argv(w, d), names=("metrics.json",), must=("overwrite",))

@case("data_lost", "evaluate_csv_exists_json_not_written")
def _(w, d):
    _user_file(d / "res" / "metrics.csv", b"mine\n")
    return Spec(eval_argv(w, d, out="res"), names=("metrics.csv",), must=("overwrite",))

@case("data_lost", "render_png_exists")
def _(w, d):
    _user_file(d / "strip.png")
    return Spec(render_argv(w.dance_npz, d / "strip.png"), names=("strip.png",), must=("overwrite",))

@case("data_lost", "render_bvh_exists")
def _(w, d):
    _user_file(d / "d.bvh")
    return Spec(render_argv(w.dance_npz, d / "d.bvh"), names=("d.bvh",), must=("overwrite",))

@case("data_lost", "skeleton_out_exists")
def _(w, d):
    _user_file(d / "s.png")
    return Spec(["skeleton", "--out", str(d / "s.png"), "--quiet"], names=("s.png",), must=("overwrite",))

@case("data_lost", "toy_data_exists")
def _(w, d):
    shutil.copytree(w.toy, d / "toy")
    return Spec(["make-toy-data", str(d / "toy"), "--n", "2", "--seconds", "2", "--quiet"], names=("toy",), must=("overwrite",))

@case("data_lost", "toy_overwrite_user_dir")
def _(w, d):
    _user_file(d / "mine" / "notes.txt")
    return Spec(["make-toy-data", str(d / "mine"), "--n", "2", "--seconds", "2", "--overwrite", "--quiet"], names=("mine",))

@case("data_lost", "toy_overwrite_toy_dir_with_user_file")
def _(w, d):
    shutil.copytree(w.toy, d / "toy"); _user_file(d / "toy" / "notes.txt")
    return Spec(["make-toy-data", str(d / "toy"), "--n", "2", "--seconds", "2", "--overwrite", "--quiet"], names=("toy",))

@case("data_lost", "toy_overwrite_replaces_with_normal_permissions")
def _(w, d):
    shutil.copytree(w.toy, d / "toy")
    def check(r):
        p = []
        info = json.loads((d / "toy" / "toy_info.json").read_text())
        if (info.get("n"), info.get("seed")) != (2, 5): p.append(f"not replaced: toy_info n={info.get('n')} seed={info.get('seed')}")
        mask = os.umask(0); os.umask(mask)
        for x in [d / "toy", *(d / "toy").rglob("*")]:
            want = (0o777 if x.is_dir() else 0o666) & ~mask
            if x.stat().st_mode & 0o777 != want:
                p.append(f"{x.relative_to(d)} has mode {x.stat().st_mode & 0o777:o}, expected {want:o}"); break
        if leftover_temps(d): p.append(f"left {leftover_temps(d)[:3]}")
        return p
    return Spec(["make-toy-data", str(d / "toy"), "--n", "2", "--seconds", "2", "--seed", "5", "--overwrite", "--quiet"],
                codes=(0,), writes=("toy",), check=check)

@case("data_lost", "train_resume_steps_equal")
def _(w, d):
    run = copy_run(w, d)
    return Spec(train_argv(w.toy, run, "--steps", 2, "--resume"), names=("step",))

@case("data_lost", "train_resume_steps_below")
def _(w, d):
    run = copy_run(w, d)
    return Spec(train_argv(w.toy, run, "--steps", 1, "--resume"), names=("step",))

@case("data_lost", "train_existing_run_without_resume")
def _(w, d):
    run = copy_run(w, d)
    return Spec(train_argv(w.toy, run, "--steps", 3), names=("run",), must=("--resume",))

def _broken_ffmpeg(d: Path) -> dict:
    b = d / "bin"; b.mkdir()
    exe = b / "ffmpeg"; exe.write_text("#!/bin/sh\necho 'ffmpeg: broken on purpose' >&2\nexit 1\n"); exe.chmod(0o755)
    return {"PATH": f"{b}{os.pathsep}{os.environ.get('PATH', '')}", "IMAGEIO_FFMPEG_EXE": str(exe)}

@case("data_lost", "dance_npz_mp4_ffmpeg_fails")
def _(w, d):
    return Spec(dance_argv(w, d, fmt="npz,mp4"), names=("d.mp4", "ffmpeg", "mp4"), env=_broken_ffmpeg(d))

@case("data_lost", "dance_npz_mp4_target_is_a_directory")
def _(w, d):
    (d / "d.mp4").mkdir()
    return Spec(dance_argv(w, d, fmt="npz,mp4"), names=("d.mp4",), must=("is a directory",))

@case("data_lost", "dance_npz_unwritable_dir", bench_only=False)
def _(w, d):
    o = d / "ro"; o.mkdir(); o.chmod(0o555)
    if os.access(o, os.W_OK): return Spec(skip="running as root: a read-only directory is writable")
    return Spec(dance_argv(w, d, out="ro/d", fmt="npz,pkl"), names=("ro",), check=lambda r: (o.chmod(0o755), [])[1])

@case("data_lost", "train_resume_removes_stale_temp")
def _(w, d):
    run = copy_run(w, d)
    stale = run / f".ldd-{dead_pid()}-abc.tmp.pt"; stale.write_bytes(b"half a checkpoint")
    def check(r):
        p = []
        if stale.exists(): p.append(f"{stale.name} is still there")
        if (run / "checkpoint.pt").exists() and checkpoint_step(run / "checkpoint.pt") != 3: p.append("checkpoint is not at step 3")
        return p
    return Spec(train_argv(w.toy, run, "--steps", 3, "--resume"), codes=(0,), writes=("run",), check=check)


# ================================================================ class 2: garbage with exit 0

for _v in ("inf", "nan", "-inf"):
    @case("garbage", f"dance_guidance_{_v}")
    def _(w, d, v=_v): return Spec(dance_argv(w, d, f"--guidance={v}"), codes=(1, 2), names=("guidance",))

@case("garbage", "dance_eta_nan")
def _(w, d):
    return Spec(dance_argv(w, d, "--eta=nan"), codes=(1, 2), names=("eta",),
                check=lambda r: ["dance has no --eta option"] if "unrecognized arguments" in r.err else [])

@case("garbage", "dance_seconds_inf")
def _(w, d): return Spec(dance_argv(w, d, "--seconds=inf"), codes=(1, 2), names=("seconds",))

@case("garbage", "dance_seconds_nan")
def _(w, d): return Spec(dance_argv(w, d, "--seconds", "nan"), codes=(1, 2), names=("seconds",))

@case("garbage", "dance_seam_blend_negative")
def _(w, d): return Spec(dance_argv(w, d, "--seam-blend=-5"), codes=(1, 2), names=("seam",))

@case("garbage", "dance_seed_motion_nan")
def _(w, d):
    poses = np.zeros((120, 24, 3), np.float32); poses[50, 3] = np.nan
    np.savez(d / "seed.npz", poses=poses, trans=np.zeros((120, 3), np.float32))
    return Spec(dance_argv(w, d, "--seed-motion", d / "seed.npz"), names=("seed.npz",))

@case("garbage", "dance_seed_motion_inf_pkl")
def _(w, d):
    poses = np.zeros((120, 72), np.float32); poses[7, 0] = np.inf
    with open(d / "seed.pkl", "wb") as fh:
        pickle.dump({"smpl_poses": poses, "smpl_trans": np.zeros((120, 3), np.float32), "smpl_scaling": np.ones(1, np.float32)}, fh)
    return Spec(dance_argv(w, d, "--seed-motion", d / "seed.pkl"), names=("seed.pkl",))

for _k, _v in (("grad_clip", "-1"), ("lr", "nan"), ("lr", "1e400"), ("dropout", "nan"), ("guidance_weight", "Infinity"),
               ("cond_drop_prob", "-0.5")):
    @case("garbage", f"train_set_{_k}_{_v.lstrip('-')}{'_neg' if _v.startswith('-') else ''}")
    def _(w, d, k=_k, v=_v): return Spec(train_argv(w.toy, d / "run", "--steps", 1, "--set", f"{k}={v}"), codes=(1, 2), names=(k,))

@case("garbage", "dance_wav_cut_in_half")
def _(w, d):
    import soundfile as sf
    sr, n = 22050, 22050 * 2
    t = np.arange(n) / sr
    sf.write(d / "cut.wav", (0.3 * np.sin(2 * np.pi * 220 * t)).astype(np.float32), sr, subtype="PCM_16")
    raw = (d / "cut.wav").read_bytes()
    held = (len(raw) - 44) // 2 // 2                      # frames left after cutting the data in half
    (d / "cut.wav").write_bytes(raw[:44 + held * 2])
    secs = held / sr
    def check(r):
        if r.code != 0: return [f"wrote d.npz although it failed"] if (d / "d.npz").exists() else []
        if r.code == 0:     # a warning must give the real length
            if "cut.wav" not in r.err or not any(s in r.err for s in (str(held), f"{secs:.1f} s", f"{secs:.2f} s", f"{secs:.3f}")):
                return [f"exit 0 without a warning naming cut.wav and its real length ({held} frames, {secs:.2f} s): {r.err[-300:]!r}"]
        return []
    return Spec(["dance", "--checkpoint", str(w.ck), "--music", str(d / "cut.wav"), "--out", str(d / "d"), "--format", "npz",
                 "--quiet", "--threads", "1"], codes=(0, 1), names=("cut.wav",), must=("truncat",),
                writes=("d.npz",), check=check)

for _opt, _v in (("--seconds", "inf"), ("--fps", "nan"), ("--freeze-pose-mm", "inf"), ("--freeze-trans-mm", "nan"),
                 ("--freeze-smooth", "-inf"), ("--norm-eps", "nan"), ("--n-frames", "-5"), ("--chunk", "0")):
    @case("garbage", f"evaluate_{_opt.lstrip('-').replace('-', '_')}_{_v.lstrip('-')}")
    def _(w, d, opt=_opt, v=_v):
        return Spec(eval_argv(w, d, f"{opt}={v}"), codes=(1, 2), names=(opt, opt.lstrip("-"), opt.lstrip("-").replace("-", "_")))

@case("garbage", "train_resume_on_other_dataset")
def _(w, d):
    run = copy_run(w, d)
    return Spec(train_argv(w.toy2, run, "--steps", 3, "--resume"), codes=(1, 2), names=("toy2", "data"), must=("--allow-new-data",))

@case("garbage", "train_resume_on_other_dataset_allowed")
def _(w, d):
    run = copy_run(w, d)
    return Spec(train_argv(w.toy2, run, "--steps", 3, "--resume", "--allow-new-data"), codes=(0,), writes=("run",),
                check=lambda r: [] if checkpoint_step(run / "checkpoint.pt") == 3 else ["checkpoint is not at step 3"])

@case("garbage", "toy_data_tempo_spread_nan")
def _(w, d):
    return Spec(["make-toy-data", str(d / "t"), "--n", "2", "--seconds", "2", "--tempo-spread", "nan", "--quiet"],
                codes=(1, 2), names=("tempo", "spread"))

@case("garbage", "render_fps_inf")
def _(w, d): return Spec(render_argv(w.dance_npz, d / "x.gif", "--fps=inf"), codes=(1, 2), names=("fps",))


# ================================================================ class 3: unbounded resources (child processes)

@case("resources", "wav_declares_2g_frames", child=True)
def _(w, d):
    (d / "big.wav").write_bytes(wav_bytes(2**31, bytes(4000), bits=8))
    return Spec(dance_argv(w, d, "--music", d / "big.wav"), names=("big.wav",))

@case("resources", "wav_declares_4ghz", child=True)
def _(w, d):
    (d / "fast.wav").write_bytes(wav_bytes(20000, bytes(40000), sr=4_000_000_000))
    return Spec(dance_argv(w, d, "--music", d / "fast.wav"), names=("fast.wav",))

@case("resources", "wav_declares_65000_channels", child=True)
def _(w, d):
    (d / "wide.wav").write_bytes(wav_bytes(4, bytes(65000 * 4), channels=65000, bits=8))
    return Spec(dance_argv(w, d, "--music", d / "wide.wav"), names=("wide.wav",))

HUGE_DANCE = (2**34, 24, 3)          # 1.2e12 values: 4.9 TB of float32

@case("resources", "seed_motion_npz_declares_huge", child=True)
def _(w, d):
    write_npz_members(d / "seed.npz", {"poses": npy_header(HUGE_DANCE), "trans": npy_header(HUGE_DANCE[:1] + (3,))})
    return Spec(dance_argv(w, d, "--seed-motion", d / "seed.npz"), names=("seed.npz",))

@case("resources", "seed_motion_npy_declares_2e40", child=True, bench_only=True)
def _(w, d):
    (d / "seed.npy").write_bytes(npy_header((2**40,)))
    return Spec(dance_argv(w, d, "--seed-motion", d / "seed.npy"), codes=(1, 2), names=("seed.npy",))

@case("resources", "evaluate_pred_npy_declares_huge", child=True)
def _(w, d):
    (d / "pred").mkdir(); (d / "pred" / "big.npy").write_bytes(npy_header(HUGE_DANCE))
    return Spec(eval_argv(w, d, pred=d / "pred"), names=("big.npy",))

@case("resources", "evaluate_music_npy_declares_huge", child=True)
def _(w, d):
    (d / "music").mkdir()
    for f in sorted(w.pred.iterdir()): (d / "music" / f"{f.stem}.npy").write_bytes(npy_header((2**40 // 438 + 1, 438)))
    return Spec(eval_argv(w, d, "--music", d / "music"), names=(".npy",))

@case("resources", "train_feature_cache_npy_declares_huge", child=True)
def _(w, d):
    "Poisoned music-feature cache entries: each must be ignored (recomputed) or refused, never loaded."
    try:
        from longdancediff.music import _key, FEATURE_SETS
        cache = d / "cache" / "features"; cache.mkdir(parents=True)
        for wav in sorted((w.toy / "all_musics").glob("*.wav")):
            (cache / f"toy-{_key(wav, None, 'toy')}.npy").write_bytes(npy_header((2**40 // FEATURE_SETS["toy"] + 1, FEATURE_SETS["toy"])))
    except (ImportError, TypeError) as e: return Spec(skip=f"the feature cache's naming changed ({e})")
    def check(r):
        return ["left a run directory although it failed"] if r.code != 0 and (d / "run").exists() else []
    return Spec(train_argv(w.toy, d / "run", "--steps", 1), codes=(0, 1), names=(".npy", "cache"), writes=("cache", "run"),
                env={"LDD_CACHE": str(d / "cache")}, check=check)

@case("resources", "render_npz_declares_huge", child=True)
def _(w, d):
    write_npz_members(d / "big.npz", {"joints": npy_header(HUGE_DANCE), "poses": npy_header(HUGE_DANCE),
                                      "trans": npy_header(HUGE_DANCE[:1] + (3,))})
    return Spec(render_argv(d / "big.npz", d / "x.png"), names=("big.npz",))

@case("resources", "pkl_reconstruct_declares_1tb", child=True)
def _(w, d):
    with open(d / "big.pkl", "wb") as fh:
        pickle.dump({"smpl_poses": _Reconstruct((1_900_000_000, 72)), "smpl_trans": _Reconstruct((1_900_000_000, 3)),
                     "smpl_scaling": np.ones(1, np.float32)}, fh, protocol=4)
    return Spec(render_argv(d / "big.pkl", d / "x.png"), names=("big.pkl",))

@case("resources", "seed_motion_pkl_declares_1tb", child=True, bench_only=True)
def _(w, d):
    with open(d / "big.pkl", "wb") as fh:
        pickle.dump({"smpl_poses": _Reconstruct((1_900_000_000, 72)), "smpl_trans": np.zeros((10, 3)),
                     "smpl_scaling": np.ones(1, np.float32)}, fh, protocol=4)
    return Spec(dance_argv(w, d, "--seed-motion", d / "big.pkl"), names=("big.pkl",))

@case("resources", "checkpoint_d_model_1e6", child=True)
def _(w, d):
    write_checkpoint(d / "big.pt", w, d_model=10**6, ff_dim=10**6)
    return Spec(dance_argv(w, d, "--checkpoint", d / "big.pt"), names=("big.pt",))

@case("resources", "checkpoint_1e5_layers", child=True)
def _(w, d):
    write_checkpoint(d / "deep.pt", w, n_layers=10**5)
    return Spec(dance_argv(w, d, "--checkpoint", d / "deep.pt"), names=("deep.pt",))

@case("resources", "checkpoint_T_1e9", child=True, bench_only=True)
def _(w, d):
    write_checkpoint(d / "long.pt", w, T=10**9)
    return Spec(dance_argv(w, d, "--checkpoint", d / "long.pt"), names=("long.pt",))

@case("resources", "bvh_declares_1e9_frames", child=True)
def _(w, d):
    hier = ("HIERARCHY\nROOT hips\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
            " End Site\n {\n  OFFSET 0 1 0\n }\n}\nMOTION\nFrames: 1000000000\nFrame Time: 0.0166667\n")
    (d / "big.bvh").write_text(hier + "0 0 0 0 0 0\n" * 3)
    return Spec(render_argv(d / "big.bvh", d / "x.png"), names=("big.bvh",))

@case("resources", "toy_data_seconds_1e9", child=True, bench_only=True)
def _(w, d):
    return Spec(["make-toy-data", str(d / "t"), "--n", "1", "--seconds", "1e9", "--quiet"], codes=(1, 2), names=("seconds",))

@case("resources", "train_set_d_model_1e6", child=True, bench_only=True)
def _(w, d):
    return Spec(train_argv(w.toy, d / "run", "--steps", 1, "--set", "d_model=1000000", "--set", "ff_dim=1000000"),
                codes=(1, 2), names=("d_model",))


# ================================================================ class 4: internal errors / unclear messages

@case("messages", "dance_guidance_1e400")
def _(w, d): return Spec(dance_argv(w, d, "--guidance=1e400"), codes=(1, 2), names=("guidance",))

LONG = 250                       # a file name of 250 characters (the usual limit is 255)

@case("messages", "dance_250_char_name")
def _(w, d):
    name = "d" * (LONG - 4)
    return Spec(dance_argv(w, d, out=name), codes=(0,), writes=(name + ".npz",),
                check=lambda r: [] if (d / (name + ".npz")).is_file() else ["the dance was not written"])

@case("messages", "skeleton_250_char_name")
def _(w, d):
    name = "s" * (LONG - 4) + ".png"
    return Spec(["skeleton", "--out", str(d / name), "--quiet"], codes=(0,), writes=(name,))

@case("messages", "render_250_char_name")
def _(w, d):
    name = "r" * (LONG - 4) + ".png"
    return Spec(render_argv(w.dance_npz, d / name), codes=(0,), writes=(name,))

@case("messages", "evaluate_250_char_name")
def _(w, d):
    name = "m" * (LONG - 5) + ".json"
    return Spec(eval_argv(w, d, out=name), codes=(0,), writes=(name, name[:-5] + ".csv"))

@case("messages", "skeleton_300_char_name")
def _(w, d):
    name = "s" * 296 + ".png"
    return Spec(["skeleton", "--out", str(d / name), "--quiet"], names=(name[:30],), must=("300 bytes",))

@case("messages", "checkpoint_weights_do_not_fit")
def _(w, d):
    write_checkpoint(d / "bad.pt", w, d_model=32, ff_dim=64)
    return Spec(dance_argv(w, d, "--checkpoint", d / "bad.pt"), names=("bad.pt",), must=("weights",))

def _evil(d: Path, name: str = "evil.pkl") -> Path:
    p = d / name
    with open(p, "wb") as fh: pickle.dump({"smpl_poses": _System(f"touch {d / 'PWNED'}")}, fh, protocol=4)
    return p

@case("messages", "render_pickle_asks_for_os_system")
def _(w, d): return Spec(render_argv(_evil(d), d / "x.png"), names=("evil.pkl",), must=("refused",))

@case("messages", "seed_motion_pickle_asks_for_os_system")
def _(w, d): return Spec(dance_argv(w, d, "--seed-motion", _evil(d)), names=("evil.pkl",), must=("refused",))

@case("messages", "evaluate_pickle_asks_for_os_system")
def _(w, d):
    (d / "pred").mkdir(); _evil(d / "pred")
    return Spec(eval_argv(w, d, pred=d / "pred"), names=("evil.pkl",), must=("refused",))

@case("messages", "train_torn_log")
def _(w, d):
    "A torn last line is what a kill during a log write leaves: it is dropped, with a warning naming the file."
    run = copy_run(w, d)
    with open(run / "log.jsonl", "a") as fh: fh.write('{"step": 3, "loss": 0.')
    def check(r):
        ok = "warning:" in r.err and "log.jsonl" in r.err and "incomplete last line" in r.err and "Warning" not in r.err
        return [] if ok else [f"no one-line warning about the torn line of log.jsonl: {r.err[-300:]!r}"]
    return Spec(train_argv(w.toy, run, "--steps", 3, "--resume"), codes=(0,), writes=("run/",), check=check)

@case("messages", "train_garbage_in_log")
def _(w, d):
    "Garbage before the last line is not a torn write: the run is refused, naming the file and the line."
    run = copy_run(w, d)
    lines = (run / "log.jsonl").read_text().splitlines(keepends=True)
    (run / "log.jsonl").write_text("".join(["not json\n"] + lines))
    return Spec(train_argv(w.toy, run, "--steps", 3, "--resume"), names=("log.jsonl",), must=("line 1",))

@case("messages", "train_config_json_garbage")
def _(w, d):
    (d / "c.json").write_text('{"lr": ')
    return Spec(["train", "--data", str(w.toy), "--out", str(d / "run"), "--config", str(d / "c.json"), "--quiet"], codes=(1, 2), names=("c.json",))

@case("messages", "dance_device_cuda_without_gpu")
def _(w, d):
    import torch
    if torch.cuda.is_available(): return Spec(skip="this machine has a CUDA GPU")
    return Spec(dance_argv(w, d, "--device", "cuda"), codes=(1, 2), names=("--device", "cuda"))

@case("messages", "dance_device_garbage")
def _(w, d): return Spec(dance_argv(w, d, "--device", "garbage"), codes=(1, 2), names=("garbage",))

@case("messages", "train_device_garbage")
def _(w, d): return Spec(train_argv(w.toy, d / "run", "--steps", 1, "--device", "garbage"), codes=(1, 2), names=("garbage",))

@case("messages", "music_is_a_directory")
def _(w, d):
    (d / "songs").mkdir()
    return Spec(dance_argv(w, d, "--music", d / "songs"), names=("songs",), must=("is a directory",))

@case("messages", "checkpoint_is_a_directory")
def _(w, d):
    (d / "ckdir").mkdir()
    return Spec(dance_argv(w, d, "--checkpoint", d / "ckdir"), names=("ckdir",), must=(("is a directory", "checkpoint.pt"),))

@case("messages", "render_dance_is_a_directory")
def _(w, d):
    (d / "dd.npz").mkdir()
    return Spec(render_argv(d / "dd.npz", d / "x.png"), names=("dd.npz",), must=("is a directory",))

@case("messages", "seed_motion_is_a_directory")
def _(w, d):
    (d / "sm.npz").mkdir()
    return Spec(dance_argv(w, d, "--seed-motion", d / "sm.npz"), names=("sm.npz",), must=("is a directory",))

def _random(p: Path, n: int = 4096) -> Path:
    p.write_bytes(np.random.default_rng(abs(hash(p.name)) % 2**32).bytes(n)); return p

def _zip_of_random(p: Path) -> Path:
    with zipfile.ZipFile(p, "w") as z: z.writestr("data.pkl", np.random.default_rng(1).bytes(512))
    return p

for _kind, _make in (("random", _random), ("empty", lambda p: (p.write_bytes(b""), p)[1])):
    @case("messages", f"checkpoint_{_kind}_bytes")
    def _(w, d, make=_make): return Spec(dance_argv(w, d, "--checkpoint", make(d / "c.pt")), names=("c.pt",))
    @case("messages", f"music_{_kind}_bytes")
    def _(w, d, make=_make): return Spec(dance_argv(w, d, "--music", make(d / "m.wav")), names=("m.wav",))
    @case("messages", f"render_pkl_{_kind}_bytes")
    def _(w, d, make=_make): return Spec(render_argv(make(d / "p.pkl"), d / "x.png"), names=("p.pkl",))
    @case("messages", f"render_npz_{_kind}_bytes")
    def _(w, d, make=_make): return Spec(render_argv(make(d / "z.npz"), d / "x.png"), names=("z.npz",))
    @case("messages", f"render_bvh_{_kind}_bytes")
    def _(w, d, make=_make): return Spec(render_argv(make(d / "b.bvh"), d / "x.png"), names=("b.bvh",))
    @case("messages", f"seed_motion_{_kind}_bytes")
    def _(w, d, make=_make): return Spec(dance_argv(w, d, "--seed-motion", make(d / "s.npz")), names=("s.npz",))
    @case("messages", f"evaluate_pred_{_kind}_bytes")
    def _(w, d, make=_make):
        (d / "pred").mkdir(); make(d / "pred" / "e.npz")
        return Spec(eval_argv(w, d, pred=d / "pred"), names=("e.npz",))

@case("messages", "checkpoint_zip_of_garbage")
def _(w, d): return Spec(dance_argv(w, d, "--checkpoint", _zip_of_random(d / "z.pt")), names=("z.pt",))

@case("messages", "music_wav_header_only")
def _(w, d):
    (d / "h.wav").write_bytes(wav_bytes(0, b""))
    return Spec(dance_argv(w, d, "--music", d / "h.wav"), names=("h.wav",))


# ================================================================ class 5: public API

def _finite(x) -> bool:
    import torch
    if isinstance(x, torch.Tensor): return bool(torch.isfinite(x.float()).all())
    return bool(np.isfinite(np.asarray(x, dtype=np.float64)).all())

def _returns_finite(shape=None):
    def check(r):
        v = r.value[0] if isinstance(r.value, tuple) else r.value
        p = [] if _finite(v) else ["the result holds NaN or inf"]
        if shape is not None and tuple(np.shape(v)) != tuple(shape): p.append(f"result shape {tuple(np.shape(v))}, expected {shape}")
        return p
    return check

def _inputs():
    import torch
    rng = np.random.default_rng(0)
    poses = (rng.normal(0, 0.3, (40, 24, 3))).astype(np.float64)
    trans = rng.normal(0, 0.1, (40, 3))
    return {"numpy_float64": (poses, trans), "numpy_float32": (poses.astype(np.float32), trans.astype(np.float32)),
            "numpy_float16": (poses.astype(np.float16), trans.astype(np.float16)),
            "torch_float32": (torch.from_numpy(poses).float(), torch.from_numpy(trans).float()),
            "torch_float16": (torch.from_numpy(poses).half(), torch.from_numpy(trans).half()),
            "torch_float64": (torch.from_numpy(poses), torch.from_numpy(trans))}

for _kind in ("numpy_float64", "numpy_float16", "torch_float16", "torch_float64"):
    @case("api", f"forward_kinematics_{_kind}")
    def _(w, d, kind=_kind):
        from longdancediff.skeleton import forward_kinematics
        rot, trans = _inputs()[kind]
        return Spec(call=lambda: forward_kinematics(rot, trans), check=_returns_finite((40, 24, 3)))

    @case("api", f"dance_{_kind}")
    def _(w, d, kind=_kind):
        from longdancediff.dance import Dance
        rot, trans = _inputs()[kind]
        return Spec(call=lambda: Dance(rot, trans).joints, check=_returns_finite((40, 24, 3)))

@case("api", "forward_kinematics_wrong_shape")
def _(w, d):
    from longdancediff.skeleton import forward_kinematics
    return Spec(call=lambda: forward_kinematics(np.zeros((40, 23, 3)), np.zeros((40, 3))), raises=(ValueError, TypeError), must=("24",))

@case("api", "dance_wrong_shape")
def _(w, d):
    from longdancediff.dance import Dance
    return Spec(call=lambda: Dance(np.zeros((40, 23, 3)), np.zeros((40, 3))), raises=(ValueError, TypeError), must=("24",))

@case("api", "dance_nan_poses")
def _(w, d):
    from longdancediff.dance import Dance
    p = np.zeros((40, 24, 3)); p[3, 3, 1] = np.nan
    return Spec(call=lambda: Dance(p, np.zeros((40, 3))), raises=(ValueError,), must=("poses",))

def _audio(kind: str):
    import torch
    from longdancediff.music import SR
    y = (0.3 * np.sin(2 * np.pi * 220 * np.arange(SR) / SR)).astype(np.float64)
    return {"numpy_float64": y, "numpy_float16": y.astype(np.float16), "torch_float32": torch.from_numpy(y).float(),
            "torch_float16": torch.from_numpy(y).half()}[kind]

for _kind in ("numpy_float64", "numpy_float16", "torch_float32", "torch_float16"):
    @case("api", f"music_features_{_kind}")
    def _(w, d, kind=_kind):
        from longdancediff.music import music_features, SR
        y = _audio(kind)
        return Spec(call=lambda: music_features(y, sr=SR, feature_set="toy"), check=_returns_finite())

@case("api", "music_features_wrong_shape")
def _(w, d):
    from longdancediff.music import music_features, SR
    return Spec(call=lambda: music_features(np.zeros((3, 4, 1000), np.float32), sr=SR, feature_set="toy"),
                raises=(ValueError, TypeError), must=("shape",))

@case("api", "music_features_nan")
def _(w, d):
    from longdancediff.music import music_features, SR
    y = np.zeros(SR, np.float32); y[5] = np.nan
    return Spec(call=lambda: music_features(y, sr=SR, feature_set="toy"), raises=(ValueError,), must=(("nan", "finite"),))

def _joints(kind: str, n: int = 240, seed: int = 0):
    import torch
    from longdancediff.metrics import procedural_dance
    j = procedural_dance("dance", n_frames=n, seed=seed).astype(np.float64)
    return {"numpy_float64": j, "numpy_float16": j.astype(np.float16), "torch_float32": torch.from_numpy(j).float(),
            "torch_float16": torch.from_numpy(j).half()}[kind]

def _finite_table(r):
    from longdancediff.evaluate import TABLE_KEYS
    bad = [k for k in TABLE_KEYS if isinstance(r.value.get(k), float) and not math.isfinite(r.value[k])]
    return [f"NaN/inf in {bad}"] if bad else []

for _kind in ("numpy_float64", "numpy_float16", "torch_float32", "torch_float16"):
    @case("api", f"evaluate_{_kind}")
    def _(w, d, kind=_kind):
        from longdancediff.evaluate import evaluate
        pred = [_joints(kind, seed=s) for s in (1, 2)]
        gt = [_joints("numpy_float64", seed=s) for s in (3, 4, 5)]
        return Spec(call=lambda: evaluate(pred, gt, n_frames=200, norm_eps=1e-3), check=_finite_table)

    @case("api", f"metric_functions_{_kind}")
    def _(w, d, kind=_kind):
        from longdancediff import metrics as M
        j = _joints(kind)
        def call():
            return [M.kinetic_features(j), M.geometric_features(j), M.pfc(j), M.foot_sliding(j), M.freezing_rate(j)]
        def check(r):
            return [f"{n} gave NaN or inf" for n, v in zip(("kinetic", "geometric", "pfc", "foot_sliding", "freezing"), r.value)
                    if not _finite(v[0] if isinstance(v, tuple) else v)]
        return Spec(call=call, check=check)

@case("api", "metric_wrong_shape")
def _(w, d):
    from longdancediff.metrics import kinetic_features
    return Spec(call=lambda: kinetic_features(np.zeros((100, 23, 3))), raises=(ValueError, TypeError), must=("24",))

@case("api", "evaluate_wrong_shape")
def _(w, d):
    from longdancediff.evaluate import evaluate
    return Spec(call=lambda: evaluate([np.zeros((300, 25, 3))] * 2, [_joints("numpy_float64", seed=s) for s in (1, 2)], n_frames=200),
                raises=(ValueError, TypeError), must=("24",))

@case("api", "metric_wrong_type")
def _(w, d):
    from longdancediff.metrics import pfc
    return Spec(call=lambda: pfc("not a dance"), raises=(ValueError, TypeError))

for _f, _v in (("lr", float("nan")), ("lr", float("inf")), ("guidance_weight", float("inf")), ("dropout", float("nan")),
               ("grad_clip", -1.0), ("cond_drop_prob", float("nan"))):
    @case("api", f"config_{_f}_{_v}")
    def _(w, d, f=_f, v=_v):
        from longdancediff.model import Config
        return Spec(call=lambda: Config(**{f: v}), raises=(ValueError,), must=(f,))


# ---------------------------------------------------------------- the dance reader: formats without what is needed

@case("messages", "seed_motion_of_joint_positions_only")
def _(w, d):
    np.save(d / "joints_only.npy", np.zeros((120, 24, 3), np.float32))
    return Spec(dance_argv(w, d, "--seed-motion", d / "joints_only.npy"), names=("joints_only.npy",), must=("joint rotations",))

@case("messages", "render_joint_positions_only_to_bvh")
def _(w, d):
    np.save(d / "joints_only.npy", np.zeros((30, 24, 3), np.float32))
    return Spec(render_argv(d / "joints_only.npy", d / "j.bvh"), names=("joints_only",), must=("BVH needs joint rotations",))

@case("messages", "render_bvh_of_another_skeleton")
def _(w, d):
    (d / "two_joints.bvh").write_text("HIERARCHY\nROOT hips\n{\n  OFFSET 0 0 0\n  CHANNELS 6 Xposition Yposition Zposition "
                                      "Zrotation Xrotation Yrotation\n  End Site\n  {\n    OFFSET 0 0.1 0\n  }\n}\n"
                                      "MOTION\nFrames: 2\nFrame Time: 0.0333333\n0 0.9 0 0 0 0\n0.1 0.9 0 0 0 0\n")
    return Spec(render_argv(d / "two_joints.bvh", d / "strip.png"), names=("two_joints.bvh",), must=("(T, 24, 3)",))

@case("api", "read_dance_at_another_frame_rate")
def _(w, d):
    from longdancediff.dance import Dance, read_dance
    Dance(np.zeros((10, 24, 3)), np.zeros((10, 3)), fps=30).save(d / "slow.npz")
    return Spec(call=lambda: read_dance(d / "slow.npz", fps=60), raises=(ValueError,), must=("slow.npz", "30 fps", "resample"))


# ================================================================ round two: the package's own files, editing, caches, options

def _own_dance(seconds: float = 3.5, fps: float = 60.0):
    from longdancediff.sampling import idle_motion
    return idle_motion(int(round(seconds * fps)), fps=fps)

def _own_bvh(d: Path, name: str = "good.bvh", seconds: float = 3.5) -> Path:
    "A BVH written by this package (frame time 0.01666667 s)."
    from longdancediff.bvh import write_bvh
    write_bvh(_own_dance(seconds), d / name)
    return d / name

@case("control", "seed_motion_own_bvh")
def _(w, d): return Spec(dance_argv(w, d, "--seed-motion", _own_bvh(d)), codes=(0,), writes=("d.npz",))

@case("control", "keyframes_own_bvh")
def _(w, d): return Spec(dance_argv(w, d, "--keyframes", _own_bvh(d), "--at", "1,2", "--seconds", "3"), codes=(0,), writes=("d.npz",))

@case("control", "keep_upper_from_own_bvh")
def _(w, d): return Spec(dance_argv(w, d, "--keep", "upper", "--from", _own_bvh(d), "--seconds", "3"), codes=(0,), writes=("d.npz",))

@case("control", "path_own_bvh")
def _(w, d): return Spec(dance_argv(w, d, "--path", _own_bvh(d), "--seconds", "3"), codes=(0,), writes=("d.npz",))

@case("control", "keyframes_one_frame_per_time")
def _(w, d):
    _own_dance(2 / 60).save(d / "two.npz")
    return Spec(dance_argv(w, d, "--keyframes", d / "two.npz", "--at", "1,2", "--seconds", "3"), codes=(0,), writes=("d.npz",))

def _shared_lists(levels: int, width: int):
    "Nested lists `width` wide and `levels` deep whose every level is one list repeated: width**levels floats, a few bytes each level."
    x = [0.5] * width
    for _ in range(levels - 1): x = [x] * width
    return x

def _toy_with(w: World, d: Path, obj) -> tuple[Path, Path]:
    "A copy of the toy dataset whose first motion file is replaced by the pickle of `obj`."
    shutil.copytree(w.toy, d / "toy")
    f = sorted((d / "toy" / "motions").glob("*.pkl"))[0]
    with open(f, "wb") as fh: pickle.dump(obj, fh, protocol=2)
    return d / "toy", f

@case("resources", "train_pickle_bomb_wide", child=True)
def _(w, d):
    "5 KB of pickle: 1100 references to one list of 1100 references to one pose of 72 floats (87 million floats: 1.6 GB before)."
    row = [0.5] * 72
    toy, f = _toy_with(w, d, {"smpl_poses": [[row] * 1100] * 1100, "smpl_trans": [[0.0] * 3] * 3, "smpl_scaling": [1.0]})
    return Spec(train_argv(toy, d / "run", "--steps", 1), names=(f.name,), must=("shared or repeated",), writes=("toy",))

for _name, _levels, _width, _bench in (("pickle_bomb_deep", 10, 9, True), ("pickle_bomb_deeper", 12, 10, True)):
    @case("resources", f"train_{_name}", child=True, bench_only=_bench)
    def _(w, d, levels=_levels, width=_width):
        toy, f = _toy_with(w, d, {"smpl_poses": _shared_lists(levels, width), "smpl_trans": _shared_lists(2, 3),
                                  "smpl_scaling": [1.0]})
        return Spec(train_argv(toy, d / "run", "--steps", 1), names=(f.name,), must=("shared or repeated",), writes=("toy",))

@case("resources", "render_pickle_nested_100000_deep", child=True)
def _(w, d):
    n = 100_000                                      # lists in lists, 100 000 deep (written by hand: pickle itself recurses)
    (d / "deep.pkl").write_bytes(b"\x80\x02" + pickle.EMPTY_LIST * n + pickle.APPEND * (n - 1) + pickle.STOP)
    return Spec(render_argv(d / "deep.pkl", d / "x.png"), names=("deep.pkl",), must=("nested",))

@case("resources", "seed_motion_pickle_bomb", child=True, bench_only=True)
def _(w, d):
    with open(d / "bomb.pkl", "wb") as fh:
        pickle.dump({"smpl_poses": _shared_lists(11, 10), "smpl_trans": np.zeros((10, 3))}, fh, protocol=4)
    return Spec(dance_argv(w, d, "--seed-motion", d / "bomb.pkl"), names=("bomb.pkl",), must=("shared or repeated",))

def _edit_case(option: str, file: str, *extra):
    "An editing refusal must name the option and the file."
    return dict(names=(file,), must=(option,))

@case("messages", "keyframes_at_30_fps")
def _(w, d):
    _own_dance(3.5, fps=30).save(d / "kf_fps30.npz")
    return Spec(dance_argv(w, d, "--keyframes", d / "kf_fps30.npz", "--at", "1,2", "--seconds", "3"),
                **_edit_case("--keyframes", "kf_fps30.npz"))

@case("messages", "keyframes_one_frame_two_times")
def _(w, d):
    _own_dance(1 / 60).save(d / "one.npz")
    return Spec(dance_argv(w, d, "--keyframes", d / "one.npz", "--at", "1,2", "--seconds", "3"), **_edit_case("--keyframes", "one.npz"))

@case("messages", "keyframes_joints_only")
def _(w, d):
    np.save(d / "joints.npy", _own_dance().joints)
    return Spec(dance_argv(w, d, "--keyframes", d / "joints.npy", "--at", "1,2", "--seconds", "3"),
                names=("joints.npy",), must=("--keyframes", "rotations"))

@case("messages", "keep_from_shorter_than_the_dance")
def _(w, d):
    _own_dance(1.0).save(d / "short.npz")
    return Spec(dance_argv(w, d, "--keep", "upper", "--from", d / "short.npz", "--seconds", "3"), **_edit_case("--from", "short.npz"))

@case("messages", "keep_lower_from_shorter_than_10_s")
def _(w, d):
    _own_dance(3.5).save(d / "good.npz")
    return Spec(dance_argv(w, d, "--keep", "lower", "--from", d / "good.npz", "--seconds", "10"), **_edit_case("--from", "good.npz"))

@case("messages", "path_1e30_metres")
def _(w, d):
    np.save(d / "far.npy", np.full((180, 3), 1e30))
    return Spec(dance_argv(w, d, "--path", d / "far.npy", "--seconds", "3"), names=("far.npy",), must=("--path", "positions"))

@case("messages", "path_dance_file_1e30_metres", bench_only=True)
def _(w, d):
    from longdancediff.dance import Dance
    Dance(np.zeros((180, 24, 3)), np.full((180, 3), 1e30)).save(d / "far.npz")
    return Spec(dance_argv(w, d, "--path", d / "far.npz", "--seconds", "3"), names=("far.npz",), must=("--path", "trans"))

@case("messages", "keyframes_poses_1e20_radians")
def _(w, d):
    from longdancediff.dance import Dance
    Dance(np.full((180, 24, 3), 1e20), np.zeros((180, 3))).save(d / "wild.npz")
    return Spec(dance_argv(w, d, "--keyframes", d / "wild.npz", "--at", "1", "--seconds", "3"), names=("wild.npz",), must=("poses",))

@case("messages", "seed_motion_poses_1e20_radians", bench_only=True)
def _(w, d):
    from longdancediff.dance import Dance
    Dance(np.full((180, 24, 3), 1e20), np.zeros((180, 3))).save(d / "wild.npz")
    return Spec(dance_argv(w, d, "--seed-motion", d / "wild.npz"), names=("wild.npz",), must=("poses",))

@case("garbage", "train_poses_1e20_radians")
def _(w, d):
    shutil.copytree(w.toy, d / "toy")
    f = sorted((d / "toy" / "motions").glob("*.pkl"))[0]
    with open(f, "rb") as fh: m = pickle.load(fh)
    m["smpl_poses"] = np.asarray(m["smpl_poses"]) * 0 + 1e20
    with open(f, "wb") as fh: pickle.dump(m, fh)
    return Spec(train_argv(d / "toy", d / "run", "--steps", 1), names=(f.name,), must=("smpl_poses",), writes=("toy",))

def _poisoned_cache(w: World, d: Path, poison) -> tuple[Spec, Path]:
    "A dance whose one cached feature entry is replaced by `poison(F)` (bytes or an array): it must be recomputed, with a warning."
    env = {"LONGDANCEDIFF_CACHE": str(d / "cache")}
    with _environ(env, d): _quiet_main(dance_argv(w, d, out="first"))
    (entry,) = (d / "cache").glob("*.npy")
    good = np.load(entry)
    bad = poison(good)
    if isinstance(bad, bytes): entry.write_bytes(bad)
    else: np.save(entry, bad)
    def check(r):
        p = [] if "ignoring the cached music features" in r.err and entry.name in r.err else [f"no warning about {entry.name}: {r.err[-300:]!r}"]
        now = np.load(entry)
        if now.shape != good.shape or not np.array_equal(now, good): p.append(f"the entry was not recomputed: shape {now.shape}")
        return p
    return Spec(dance_argv(w, d), codes=(0,), writes=("d.npz", "cache"), env=env, check=check), entry

@case("garbage", "feature_cache_truncated")
def _(w, d): return _poisoned_cache(w, d, lambda F: _npy_bytes(F)[:200])[0]

@case("garbage", "feature_cache_lengthened_216000_frames")
def _(w, d): return _poisoned_cache(w, d, lambda F: np.zeros((216_000, F.shape[1]), np.float32))[0]

@case("garbage", "feature_cache_huge_values")
def _(w, d): return _poisoned_cache(w, d, lambda F: (F * 0 + 1e30).astype(np.float32))[0]

@case("garbage", "feature_cache_float_max", bench_only=True)
def _(w, d): return _poisoned_cache(w, d, lambda F: np.full_like(F, np.finfo(np.float32).max))[0]

@case("garbage", "feature_cache_beats_not_0_or_1", bench_only=True)
def _(w, d): return _poisoned_cache(w, d, lambda F: F + 0.25)[0]

def _npy_bytes(F) -> bytes:
    b = io.BytesIO(); np.save(b, F); return b.getvalue()

@case("messages", "train_steps_and_set_steps_abc")
def _(w, d): return Spec(train_argv(w.toy, d / "run", "--steps", 10, "--set", "steps=abc"), codes=(2,), names=("steps",))

@case("messages", "train_set_steps_abc")
def _(w, d): return Spec(train_argv(w.toy, d / "run", "--set", "steps=abc"), codes=(2,), names=("steps",), must=("'abc'",))

@case("messages", "train_set_grad_clip_negative_says_number")
def _(w, d):
    return Spec(train_argv(w.toy, d / "run", "--steps", 1, "--set", "grad_clip=-1"), codes=(2,), names=("grad_clip",),
                must=("-1",), check=lambda r: ["says 'must be an integer' of a float field"] if "integer" in r.err else [])

@case("messages", "render_fps_1e-6")
def _(w, d): return Spec(render_argv(w.dance_npz, d / "x.gif", "--fps", "1e-6"), codes=(2,), names=("--fps",), must=("1e-6",))

@case("messages", "evaluate_allow_short_names_the_short_file")
def _(w, d):
    shutil.copytree(w.pred, d / "pred")
    _own_dance(59 / 60).save(d / "pred" / "tiny_one.npz")
    return Spec(eval_argv(w, d, pred=d / "pred"), names=("tiny_one",))

for _cmd in ("dance", "train"):
    @case("messages", f"{_cmd}_device_meta")
    def _(w, d, cmd=_cmd):
        argv = dance_argv(w, d, "--device", "meta") if cmd == "dance" else train_argv(w.toy, d / "run", "--steps", 1, "--device", "meta")
        return Spec(argv, codes=(1, 2), names=("meta",), must=("--device",))

for _url in ("https://example.com/songs/a.wav", "ftp://example.com/a.wav"):
    @case("messages", f"music_url_{_url.split(':')[0]}", bench_only=_url.startswith("ftp"))
    def _(w, d, url=_url): return Spec(dance_argv(w, d, "--music", url), names=(url,), must=("URL",))

@case("control", "out_with_dots_in_the_stem")
def _(w, d): return Spec(dance_argv(w, d, out="my.dance.v1.5"), codes=(0,), writes=("my.dance.v1.5.npz",))

@case("messages", "out_unknown_suffix_names_out")
def _(w, d): return Spec(dance_argv(w, d, out="d.npzz"), codes=(2,), names=("npzz",), must=("--out",))

@case("control", "out_existing_directory_writes_inside")
def _(w, d):
    (d / "out").mkdir()
    argv = dance_argv(w, d); argv[argv.index("--out") + 1] = str(d / "out") + "/"
    return Spec(argv, codes=(0,), writes=("out/dance.npz",))

@case("control", "out_existing_directory_without_slash_writes_inside")
def _(w, d):
    (d / "out").mkdir()
    return Spec(dance_argv(w, d, out="out"), codes=(0,), writes=("out/dance.npz",))

@case("api", "generate_features_1e30")
def _(w, d):
    from longdancediff.sampling import load_dance_model, generate
    model = load_dance_model(w.ck)
    F = np.full((120, model.config.music_dim), 1e30, np.float32)
    return Spec(call=lambda: generate(model, F, seconds=1), raises=(ValueError,), must=("music features",))


def selected(include_bench: bool = False) -> list[Case]:
    return [c for c in CASES if include_bench or not c.bench_only]
