"""What the benchmarks share: one description of the machine they ran on, the version of the code they ran
(`code_version`), and the stored model several of them study.

Every benchmark prints `machine()` before its figures, so that a figure copied from its output keeps the CPU, the
versions and the threads it was measured with. Run a benchmark as `python benchmarks/NAME.py`: Python then finds
this module beside it.
"""
import os
import platform
from pathlib import Path

HERE = Path(__file__).resolve().parent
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
