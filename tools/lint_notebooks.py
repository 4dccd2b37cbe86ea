"""Notebook rules that nbdev's doc processing relies on.

When nbdev processes notebooks for the docs (nbdev-docs, nbdev-proc-nbs, tools/build_docs.py) it executes
every exported cell and every cell that contains an import, so that `show_doc` can run. A cell that mixes
imports with other code is then executed out of context and breaks the docs build. This script lists such
cells; keep imports in cells of their own.

    python tools/lint_notebooks.py [nbs]     # exit 1 if a notebook breaks the rule
"""
import ast
import sys
from pathlib import Path

import nbformat

DIRECTIVES_RUN = {"export", "exports", "exporti", "exec_doc"}


def directives(src: str) -> set:
    out = set()
    for line in src.splitlines():
        if not line.startswith("#|"): break
        out.add(line[2:].strip().split(":")[0].split()[0] if line[2:].strip() else "")
    return out


def problems(path: Path):
    nb = nbformat.read(path, as_version=4)
    for i, c in enumerate(nb.cells):
        if c.cell_type != "code" or not c.source.strip(): continue
        d = directives(c.source)
        if d & DIRECTIVES_RUN or "eval: false" in c.source: continue
        try: tree = ast.parse(c.source)
        except SyntaxError: continue   # IPython magics; nbdev skips them too
        has_import = any(isinstance(n, (ast.Import, ast.ImportFrom)) for n in ast.walk(tree))
        other = [n for n in tree.body if not isinstance(n, (ast.Import, ast.ImportFrom))]
        if has_import and other:
            first = c.source.strip().splitlines()[0][:70]
            yield f"{path.name} cell {i}: imports mixed with other code (nbdev runs it when building docs): {first!r}"


def main(argv):
    root = Path(argv[0] if argv else "nbs")
    found = [p for f in sorted(root.glob("*.ipynb")) for p in problems(f)]
    for p in found: print(p)
    print(f"lint: {len(found)} problem cells")
    return 1 if found else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
