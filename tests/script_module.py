"""Import a script of the repository (a benchmark or a tool, not part of the package) as a module, by its path."""
import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def load_script(relpath: str):
    "The module of `ROOT / relpath`, executed fresh (e.g. 'benchmarks/ablation.py')."
    path = ROOT / relpath
    spec = importlib.util.spec_from_file_location("script_" + path.stem, path)
    mod = importlib.util.module_from_spec(spec); spec.loader.exec_module(mod)
    return mod
