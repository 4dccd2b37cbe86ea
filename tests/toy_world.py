"""Helpers shared by the data tests: one small toy dataset, and copying and fingerprinting directories."""
import hashlib
import shutil
from pathlib import Path

from longdancediff.toy import make_toy_dataset


def small_toy_set(tmp_path_factory) -> Path:
    "A small toy dataset (6 dances of 6 s, 3 music pieces: one each for train, val, test)."
    return make_toy_dataset(tmp_path_factory.mktemp("toy") / "aist_plusplus_final", n=6, seconds=6, seed=3, progress=False)


def copy_dir(root: Path, tmp_path: Path) -> Path:
    "A copy of `root` under `tmp_path`, to break without touching the shared set."
    dst = tmp_path / "copy"
    shutil.copytree(root, dst)
    return dst


def digest(root: Path) -> dict:
    "SHA-256 of every file under `root`, by relative path."
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(root.rglob("*")) if p.is_file()}
