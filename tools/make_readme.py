"""Write README.md from nbs/index.ipynb without Quarto (what `nbdev-readme` does with Quarto).

    python tools/make_readme.py          # write README.md
    python tools/make_readme.py --check  # exit 1 if README.md is out of date
"""
import re
import sys
from pathlib import Path

import nbformat

ROOT = Path(__file__).resolve().parents[1]
HEADER = "<!-- generated from nbs/index.ipynb by tools/make_readme.py: edit the notebook, not this file -->\n\n"


def relink(md: str) -> str:
    """Relative links and images are relative to nbs/ in the notebook and to the root in the README:
    `images/x.png` and `13_reproduce.ipynb` gain `nbs/`, `../CHANGELOG.md` loses `../`."""
    def sub(m):
        t = m.group(1)
        return "](" + (t[3:] if t.startswith("../") else "nbs/" + t)
    return re.sub(r"\]\((?![a-z]+:|#|/)([^)\s]+)", sub, md)


def render(nb_path: Path = ROOT / "nbs" / "index.ipynb") -> str:
    nb = nbformat.read(nb_path, as_version=4)
    parts = []
    for cell in nb.cells:
        src = cell.source.strip()
        if not src or src.startswith("#| hide"):
            continue
        if cell.cell_type == "markdown":
            src = relink(src)
            parts.append(src)
        else:
            parts.append("```python\n" + src + "\n```")
    return HEADER + "\n\n".join(parts) + "\n"


def main(argv):
    text = render()
    readme = ROOT / "README.md"
    if "--check" in argv:
        if not readme.exists() or readme.read_text() != text:
            print("README.md is out of date: run python tools/make_readme.py")
            return 1
        return 0
    readme.write_text(text)
    print("wrote", readme)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
