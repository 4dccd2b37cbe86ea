"""The package as others get it: metadata files, and the sdist and wheel that `python -m build` makes.

The fast checks (license, citation, workflows, model card) always run. The build checks build an sdist, then a
wheel from it, install the wheel into a fresh virtual environment, and make a dance from an empty folder, so they
take a minute or two: they run only with LDD_BUILD_TEST=1 (`.ci/run` sets it in a step of its own).
"""
import os
import re
import shutil
import subprocess
import sys
import tarfile
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pytest
import yaml

import longdancediff

ROOT = Path(__file__).resolve().parents[1]
BUILD = os.environ.get("LDD_BUILD_TEST") == "1"
needs_build = pytest.mark.skipif(not BUILD, reason="builds and installs the package: set LDD_BUILD_TEST=1")
# what the wheel must carry for `longdancediff dance` to work without the source tree, and the card that describes it
WHEEL_ASSETS = ("assets/demo.pt", "assets/demo.ogg", "assets/smpl_skeleton.json", "assets/MODEL_CARD.md")


def _pyproject() -> dict:
    tomllib = pytest.importorskip("tomllib")                            # Python 3.11+
    return tomllib.loads((ROOT / "pyproject.toml").read_text())


# ---- fast checks --------------------------------------------------------------------------------------------------

def test_license_is_apache_2_and_declared():
    text = (ROOT / "LICENSE").read_text()
    assert "Apache License" in text and "Version 2.0, January 2004" in text
    assert "END OF TERMS AND CONDITIONS" in text and "9. Accepting Warranty or Additional Liability." in text
    assert "Copyright [yyyy]" not in text and "longdancediff developers" in text
    project = _pyproject()["project"]
    assert project["license"] == "Apache-2.0"
    assert "LICENSE" in project["license-files"]


def test_citation_matches_package():
    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    for key in ("cff-version", "message", "title", "authors"):       # the keys CFF 1.2.0 requires
        assert cff.get(key), key
    assert cff["cff-version"] == "1.2.0"
    assert cff["title"] == "longdancediff"
    assert str(cff["version"]) == longdancediff.__version__, "bump CITATION.cff's version with __version__"
    assert cff["license"] == _pyproject()["project"]["license"]
    assert cff["repository-code"] == _pyproject()["project"]["urls"]["Repository"]
    paper = cff["preferred-citation"]
    assert paper["title"].startswith("LongDanceDiff: Long-term Dance Generation")
    assert [a["family-names"] for a in paper["authors"]] == ["Yang", "Yang", "Wang"]
    assert all(a.get("given-names") for a in paper["authors"])


def test_workflows_parse_and_run_ci():
    wf = ROOT / ".github" / "workflows"
    test = yaml.safe_load((wf / "test.yaml").read_text())
    on = test.get("on", test.get(True))                                 # YAML 1.1 reads a bare `on` as True
    assert "push" in on and "pull_request" in on
    steps = test["jobs"]["test"]["steps"]
    assert any(s.get("run", "").strip() == "bash .ci/run" for s in steps)
    deploy = yaml.safe_load((wf / "deploy.yaml").read_text())
    assert deploy.get("on", deploy.get(True))["push"]["branches"] == ["main"]
    runs = " ".join(s.get("run", "") for job in deploy["jobs"].values() for s in job["steps"])
    uses = [s.get("uses", "") for job in deploy["jobs"].values() for s in job["steps"]]
    assert "torch==2.13.0" in runs and "nbdev-docs" in runs
    assert any(u.startswith("actions/deploy-pages@") for u in uses)


def test_model_card_is_packaged_and_linked():
    card = (ROOT / "longdancediff" / "assets" / "MODEL_CARD.md").read_text()
    assert "assets/*" in _pyproject()["tool"]["setuptools"]["package-data"]["longdancediff"]
    readme = (ROOT / "README.md").read_text()
    assert "longdancediff/assets/MODEL_CARD.md" in readme
    # the README gives the model a paragraph; its scores are the card's, with the benchmark's row for the demo model
    assert re.search(r"^\| demo model \| 0 % \| [0-9.]+ \|", card, re.M)
    assert not re.search(r"^\| demo model \|", readme, re.M)
    assert "Beat Align" in card and "for free" in card


# ---- build, install, run ------------------------------------------------------------------------------------------

def _run(cmd, cwd, env=None, timeout=900):
    r = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert r.returncode == 0, f"{' '.join(map(str, cmd))} exited {r.returncode}:\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}"
    return r


@pytest.fixture(scope="module")
def dists(tmp_path_factory):
    "(sdist, wheel): the sdist built from the source tree, the wheel built from the sdist (python -m build's default)."
    out = tmp_path_factory.mktemp("dist")
    egg = ROOT / "longdancediff.egg-info"                               # the sdist step writes it into the tree
    had_egg = egg.exists()
    try: _run([sys.executable, "-m", "build", "--outdir", str(out), str(ROOT)], cwd=ROOT)
    finally:
        if not had_egg: shutil.rmtree(egg, ignore_errors=True)
    sdists, wheels = sorted(out.glob("*.tar.gz")), sorted(out.glob("*.whl"))
    assert len(sdists) == 1 and len(wheels) == 1, sorted(out.iterdir())
    return sdists[0], wheels[0]


@needs_build
def test_wheel_contents(dists):
    names = set(zipfile.ZipFile(dists[1]).namelist())
    for a in WHEEL_ASSETS: assert f"longdancediff/{a}" in names, a
    info = f"longdancediff-{longdancediff.__version__}.dist-info"
    assert f"{info}/licenses/LICENSE" in names
    meta = zipfile.ZipFile(dists[1]).read(f"{info}/METADATA").decode()
    assert "License-Expression: Apache-2.0" in meta
    assert not any(n.startswith(("nbs/", "tests/")) for n in names)


@needs_build
def test_sdist_contents(dists):
    top = f"longdancediff-{longdancediff.__version__}"
    with tarfile.open(dists[0]) as t: names = set(t.getnames())
    for f in ("LICENSE", "CITATION.cff", "README.md", "CHANGELOG.md", "CONTRIBUTING.md", "pyproject.toml",
              "longdancediff/assets/MODEL_CARD.md", "nbs/speed.md", "nbs/sidebar.yml"):
        assert f"{top}/{f}" in names, f
    # the notebooks are the source of the package and of its docs: an sdist without them could not be rebuilt
    nbs = sorted(p.name for p in (ROOT / "nbs").glob("*.ipynb"))
    assert nbs and all(f"{top}/nbs/{n}" in names for n in nbs), [n for n in nbs if f"{top}/nbs/{n}" not in names]
    assert f"{top}/nbs/_quarto.yml" in names


@needs_build
def test_installed_wheel_makes_a_dance(dists, tmp_path):
    "A fresh venv with only torch and the wheel: `longdancediff dance` works from an empty folder."
    import torch
    venv = tmp_path / "venv"
    _run([sys.executable, "-m", "venv", str(venv)], cwd=tmp_path)
    py, exe = venv / "bin" / "python", venv / "bin" / "longdancediff"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV", "PYTHONHOME")}
    env.update(OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", MPLBACKEND="Agg")
    # the torch this suite runs on first (the CPU build, from the cache), so the wheel's `torch>=2.2` is already met
    _run([str(py), "-m", "pip", "install", "-q", f"torch=={torch.__version__.split('+')[0]}"], cwd=tmp_path, env=env)
    _run([str(py), "-m", "pip", "install", "-q", str(dists[1])], cwd=tmp_path, env=env)
    work = tmp_path / "empty"; work.mkdir()
    where = _run([str(py), "-c", "import longdancediff; print(longdancediff.__file__)"], cwd=work, env=env).stdout
    assert Path(where.strip()).is_relative_to(venv), where
    _run([str(exe), "dance", "--seconds", "2", "--out", "d", "--format", "npz", "--quiet"], cwd=work, env=env, timeout=600)
    assert sorted(p.name for p in work.iterdir()) == ["d.npz"]
    with np.load(work / "d.npz") as d:
        shapes = {k: d[k].shape for k in ("poses", "trans", "joints")}
        finite = all(np.isfinite(d[k]).all() for k in shapes)
    assert shapes == {"poses": (120, 24, 3), "trans": (120, 3), "joints": (120, 24, 3)}    # 2 s at 60 fps
    assert finite
    card = _run([str(py), "-c", "from importlib.resources import files; "
                 "print(files('longdancediff').joinpath('assets/MODEL_CARD.md').read_text()[:40])"], cwd=work, env=env)
    assert card.stdout.startswith("# Model card")
