"""Import a script of the repository (a benchmark or a tool, not part of the package) as a module, by its path, with its
folder on the import path as when it is run (the benchmarks import `bench_common` from theirs)."""
import importlib.util
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def load_script(relpath: str):
    "The module of `ROOT / relpath`, executed fresh (e.g. 'benchmarks/experiments/ablation.py')."
    path = ROOT / relpath
    if str(path.parent) not in sys.path: sys.path.insert(0, str(path.parent))   # as `python path` does: its helpers beside it
    spec = importlib.util.spec_from_file_location("script_" + path.stem, path)
    mod = importlib.util.module_from_spec(spec); spec.loader.exec_module(mod)
    return mod
