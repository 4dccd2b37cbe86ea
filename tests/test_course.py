"""Checks that keep the notebooks a course, each a small function with a unit test on a tiny crafted notebook.

The rules, checked for every notebook in `nbs/` (the index, the overview page, is exempt from a, b and d):

(a) **Paper.** It names the part of the paper it implements: a markdown paragraph that starts with `**Paper.**`
    and names a section ("Section 3.2", "section 4.1") or says the topic is not in the paper ("not in the paper",
    "None of this is in the paper", "The paper does not ...").
(b) **Figure.** It shows at least one figure: an image output (png, svg, gif, jpeg) or an image in markdown
    (`![..](..)` or `<img ...>`).
(c) **Math.** Every math span would render: `$` and `$$` are balanced, no control character sits where a
    backslash was (a Python string that turned `\\frac` into a form feed and `rac`), and every macro is a known one.
(d) **Order.** No public name is used before the notebook that defines it: a code cell that imports or uses a name
    exported by a later notebook, or backticked prose that names one, is an error. The documented exception: a
    section whose `##` heading contains "the trained model" may use the package as a black box (its prose says
    so), e.g. the bundled demo model dancing with the package's `generate` before the sampler is taught.
    A dictionary key or parameter that happens to share a later public name is written quoted in prose, `"diversity"`.
    The engineering notebooks, numbered 20 and up, sit beside the course rather than after it: any notebook may use
    their names (speed settings such as `precision_context`), and one that does links to them.

    pytest -q tests/test_course.py
"""
import ast
import builtins
import io
import re
import tokenize
from functools import lru_cache
from pathlib import Path

import nbformat
import pytest
from nbformat.v4 import new_code_cell, new_markdown_cell, new_notebook, new_output

ROOT = Path(__file__).resolve().parents[1]
NBS = ROOT / "nbs"
NOTEBOOKS = sorted(p.name for p in NBS.glob("*.ipynb"))
COURSE = [n for n in NOTEBOOKS if n != "index.ipynb"]
EXEMPT_HEADING = "the trained model"
BESIDE_RE = re.compile(r"[2-9]\d")        # the engineering notebooks, 20 and up, beside the course


def _md(nb): return [(i, c.source) for i, c in enumerate(nb.cells) if c.cell_type == "markdown"]


# (a) the paper section ------------------------------------------------------------------------------------------
PAPER_RE = re.compile(r"\bsection\s+\d|not in the paper|none of this is in the paper|the paper does not", re.I)

def paper_problems(nb) -> list[str]:
    "Problems with the `**Paper.**` statement of notebook `nb`: none when a paragraph names a section or says 'not in the paper'."
    paras = [p for _, s in _md(nb) for p in re.split(r"\n\s*\n", s) if p.lstrip().startswith("**Paper.**")]
    if not paras: return ["no paragraph starting with **Paper.** (name the paper's section, or say it is not in the paper)"]
    if not any(PAPER_RE.search(p) for p in paras):
        return [f"the **Paper.** paragraph names no section and does not say 'not in the paper': {paras[0][:80]!r}"]
    return []


# (b) a figure ---------------------------------------------------------------------------------------------------
IMAGE_MIMES = ("image/png", "image/svg+xml", "image/gif", "image/jpeg")
MD_IMAGE_RE = re.compile(r"!\[[^\]]*\]\([^)]+\)|<img\s", re.I)

def figure_problems(nb) -> list[str]:
    "Empty when notebook `nb` has an image output or an image in markdown."
    for c in nb.cells:
        if c.cell_type == "markdown" and MD_IMAGE_RE.search(c.source): return []
        if c.cell_type == "code" and any(m in o.get("data", {}) for o in c.get("outputs", []) for m in IMAGE_MIMES): return []
    return ["no figure: no image output and no image in markdown"]


# (c) math that renders ------------------------------------------------------------------------------------------
KNOWN_MACROS = set("""
alpha beta gamma delta epsilon varepsilon zeta eta theta vartheta iota kappa lambda mu nu xi pi varpi rho varrho sigma
varsigma tau upsilon phi varphi chi psi omega Gamma Delta Theta Lambda Xi Pi Sigma Upsilon Phi Psi Omega
frac tfrac dfrac sqrt sum prod int oint lim log exp sin cos tan arg max min sup inf det mod bmod pmod
hat widehat tilde widetilde bar overline underline vec dot ddot boldsymbol mathbf mathrm mathcal mathbb mathit mathsf
mathtt text textrm textbf textit texttt operatorname
left right big Big bigg Bigg bigl bigr Bigl Bigr lVert rVert lvert rvert Vert vert langle rangle angle lceil rceil
lfloor rfloor in notin ni subset subseteq supset cup cap setminus emptyset forall exists neg land lor
le leq ge geq neq ne approx sim simeq equiv propto ll gg pm mp times cdot cdots ldots dots vdots ddots div ast star circ
oplus otimes odot to gets rightarrow leftarrow Rightarrow Leftarrow leftrightarrow mapsto implies iff uparrow downarrow
partial nabla infty top bot perp parallel mid nmid prime ell hbar Re Im aleph
quad qquad space hspace phantom displaystyle textstyle scriptstyle underbrace overbrace stackrel overset underset
begin end cases matrix pmatrix bmatrix aligned tag label limits nolimits not colon
""".split())
CONTROL_RE = re.compile(r"[\x00-\x08\x0b\x0c\x0e-\x1f]")

def _strip_code(md: str) -> str:
    "Markdown without fenced code blocks, inline code and escaped dollars (none of them is math)."
    md = re.sub(r"^( {4,}|\t).*$", "", re.sub(r"```.*?```", "", md, flags=re.S), flags=re.M)
    return re.sub(r"`[^`\n]*`", "", md).replace(r"\$", "")

def math_spans(md: str) -> tuple[list[str], list[str]]:
    "The math spans of markdown `md` (display `$$..$$` and inline `$..$`) and the problems with its dollar signs."
    text, spans, problems = _strip_code(md), [], []
    if text.count("$$") % 2: problems.append("unbalanced $$ (an odd number of them)")
    spans += re.findall(r"\$\$(.+?)\$\$", text, flags=re.S)
    rest = re.sub(r"\$\$(.+?)\$\$", " ", text, flags=re.S)
    for para in re.split(r"\n\s*\n", rest):
        if para.count("$") % 2: problems.append(f"unbalanced $ in {para.strip()[:60]!r}")
        spans += re.findall(r"\$([^$]+)\$", para)
    return spans, problems

def math_problems(nb) -> list[str]:
    "Math in the markdown of notebook `nb` that would not render: unbalanced dollars, control characters, unknown macros."
    out = []
    for i, c in enumerate(nb.cells):
        texts = [c.source] + [o.get("data", {}).get("text/markdown", "") for o in c.get("outputs", [])]
        for t in texts:
            t = "".join(t) if isinstance(t, list) else t
            for m in CONTROL_RE.finditer(t):
                out.append(f"cell {i}: control character {m.group()!r} before {t[m.end():m.end() + 12]!r} (a lost backslash?)")
        if c.cell_type != "markdown": continue
        spans, problems = math_spans(c.source)
        out += [f"cell {i}: {p}" for p in problems]
        for s in spans:
            if "\t" in s: out.append(f"cell {i}: a tab inside math {s[:40]!r} (\\t of \\tilde, \\top, \\times lost?)")
            for name in re.findall(r"\\([A-Za-z]+)", s):
                if name not in KNOWN_MACROS: out.append(f"cell {i}: unknown macro \\{name} in {s[:50]!r}")
    return out


# (d) no name before the notebook that defines it ----------------------------------------------------------------
def _directives(src: str) -> set:
    out = set()
    for line in src.splitlines():
        if not line.startswith("#|"): break
        out.update(line[2:].replace(":", " ").split()[:1])
    return out

def _code(src: str) -> str:
    "Cell source without IPython magics and shell lines, so that `ast` can read it."
    return "\n".join("" if l.lstrip().startswith(("%", "!")) else l for l in src.splitlines())

def _parse(src: str):
    try: return ast.parse(_code(src))
    except SyntaxError: return None

def defined_names(nb) -> set:
    "Public names that the exported cells of notebook `nb` define at top level (functions, classes, constants)."
    names = set()
    for c in nb.cells:
        if c.cell_type != "code" or not _directives(c.source) & {"export", "exports"}: continue
        tree = _parse(c.source)
        for node in (tree.body if tree else []):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)): names.add(node.name)
            elif isinstance(node, (ast.Assign, ast.AnnAssign)):
                for t in (node.targets if isinstance(node, ast.Assign) else [node.target]):
                    names.update(n.id for n in ast.walk(t) if isinstance(n, ast.Name))
    return {n for n in names if not n.startswith("_")}

def _bound(nb) -> set:
    "Every name notebook `nb` binds itself (assignments, defs, arguments, imports from outside the package)."
    out = set()
    for c in nb.cells:
        tree = _parse(c.source) if c.cell_type == "code" else None
        for n in ast.walk(tree) if tree else []:
            if isinstance(n, ast.Name) and isinstance(n.ctx, (ast.Store, ast.Del)): out.add(n.id)
            elif isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)): out.add(n.name)
            elif isinstance(n, ast.arg): out.add(n.arg)
            elif isinstance(n, ast.Import): out.update((a.asname or a.name).split(".")[0] for a in n.names)
            elif isinstance(n, ast.ImportFrom) and not (n.module or "").startswith("longdancediff"):
                out.update(a.asname or a.name for a in n.names)
    return out

def _exempt_cells(nb) -> set:
    "Indices of the cells in a section whose `##` heading contains 'the trained model' (the documented exception)."
    out, inside = set(), False
    for i, c in enumerate(nb.cells):
        if c.cell_type == "markdown":
            m = re.match(r"\s*(#{1,2})\s+(.*)", c.source)
            if m: inside = EXEMPT_HEADING in m.group(2).lower()
        if inside: out.add(i)
    return out

BACKTICK_RE = re.compile(r"`([A-Za-z_]\w*)(?=[`(.\[])")

def used_names(nb) -> list[tuple[int, str]]:
    "`(cell, name)` for every package name notebook `nb` uses: imports from the package, free names, backticked prose."
    bound, skip, out = _bound(nb), _exempt_cells(nb), []
    for i, c in enumerate(nb.cells):
        if i in skip: continue
        if c.cell_type == "markdown":
            out += [(i, n) for n in BACKTICK_RE.findall(c.source) if n not in bound]
            continue
        tree = _parse(c.source) if c.cell_type == "code" else None
        for n in ast.walk(tree) if tree else []:
            if isinstance(n, ast.ImportFrom) and (n.module or "").startswith("longdancediff"):
                out += [(i, a.name) for a in n.names]
            elif isinstance(n, ast.Name) and isinstance(n.ctx, ast.Load) and n.id not in bound and not hasattr(builtins, n.id):
                out.append((i, n.id))
            elif isinstance(n, ast.Attribute) and isinstance(n.value, ast.Name) and n.value.id in ("longdancediff", "ldd"):
                out.append((i, n.attr))
    return out

def order_problems(nbs: dict) -> list[str]:
    "For `{notebook name: notebook}` in course order: every use of a public name before the notebook that defines it."
    names = list(nbs)
    first = {}
    for k, name in enumerate(names):
        for n in defined_names(nbs[name]): first.setdefault(n, k)
    out = []
    for k, name in enumerate(names):
        if name == "index.ipynb": continue
        for i, n in sorted(set(used_names(nbs[name]))):
            if first.get(n, -1) > k and not BESIDE_RE.match(names[first[n]]):
                out.append(f"{name} cell {i}: uses `{n}`, defined later in {names[first[n]]}")
    return out


# the checks on tiny crafted notebooks: each one fails when it should ----------------------------------------------
def _nb(*cells): return new_notebook(cells=list(cells))

def test_paper_check():
    assert paper_problems(_nb(new_markdown_cell("# T\n\n**Paper.** Section 3.2, eq. 2."))) == []
    assert paper_problems(_nb(new_markdown_cell("**Paper.** None of this is in the paper; it makes the method usable."))) == []
    assert "no paragraph" in paper_problems(_nb(new_markdown_cell("# T\n\nSection 3.2 is about noise.")))[0]
    assert "names no section" in paper_problems(_nb(new_markdown_cell("**Paper.** The diffusion part.")))[0]

def test_figure_check():
    fig = new_code_cell("plt.plot([1])", outputs=[new_output("display_data", data={"image/png": "iVBOR", "text/plain": "<Figure>"})])
    assert figure_problems(_nb(new_markdown_cell("# T"), fig)) == []
    assert figure_problems(_nb(new_markdown_cell("![overview](images/overview.png)"))) == []
    text_only = new_code_cell("print(1)", outputs=[new_output("stream", name="stdout", text="1\n")])
    assert figure_problems(_nb(new_markdown_cell("# T"), text_only)) != []

def test_math_check():
    good = _nb(new_markdown_cell(r"One $\tilde\beta_t$ and $$\frac{1}{n}\sum_i x_i^\top y_i$$ and `$HOME` costs \$5."))
    assert math_problems(good) == []
    lost = _nb(new_markdown_cell("$$\x0crac{1}{n}$$ and $\tilde K$"))       # a Python string ate \f and \t
    probs = math_problems(lost)
    assert any("control character" in p for p in probs) and any("tab inside math" in p for p in probs)
    assert any("unbalanced $" in p for p in math_problems(_nb(new_markdown_cell(r"a $\alpha and b"))))
    assert any("unbalanced $$" in p for p in math_problems(_nb(new_markdown_cell(r"$$\alpha"))))
    assert any(r"unknown macro \fracc" in p for p in math_problems(_nb(new_markdown_cell(r"$\fracc{1}{2}$"))))
    doc = new_code_cell("show_doc(f)", outputs=[new_output("display_data", data={"text/markdown": "$\x0crac12$"})])
    assert any("control character" in p for p in math_problems(_nb(doc)))

def test_order_check():
    early = _nb(new_code_cell("#| export\ndef noise(x): return x\nLIMIT = 3"))
    later = _nb(new_code_cell("#| export\nclass Sampler: pass\ndef generate(m): return m"))
    ok = _nb(new_markdown_cell("Uses `noise(x)` and `LIMIT`."), new_code_cell("from longdancediff.a import noise\nnoise(1)"))
    assert order_problems({"01_a.ipynb": early, "02_b.ipynb": ok, "03_c.ipynb": later}) == []
    bad_code = _nb(new_code_cell("from longdancediff.c import generate\ngenerate(1)"))
    bad_prose = _nb(new_markdown_cell("The sampler `Sampler` comes later."))
    probs = order_problems({"01_a.ipynb": early, "02_b.ipynb": bad_code, "03_c.ipynb": later, "04_d.ipynb": bad_prose})
    assert probs == ["02_b.ipynb cell 0: uses `generate`, defined later in 03_c.ipynb"], probs   # 04 comes after 03: fine
    own = _nb(new_code_cell("generate = lambda m: m\ngenerate(2)"), new_markdown_cell("our own `generate`"))
    assert order_problems({"02_b.ipynb": own, "03_c.ipynb": later}) == []           # a local name of its own
    exempt = _nb(new_markdown_cell("## Dancing with the trained model"), new_code_cell("from longdancediff.c import generate"),
                 new_markdown_cell("## Next part"), new_code_cell("from longdancediff.c import generate"))
    assert order_problems({"02_b.ipynb": exempt, "03_c.ipynb": later}) == ["02_b.ipynb cell 3: uses `generate`, defined later in 03_c.ipynb"]
    assert order_problems({"index.ipynb": bad_code, "03_c.ipynb": later}) == []      # the overview may name anything
    beside = _nb(new_code_cell("#| export\ndef generate(m): return m"))
    assert order_problems({"02_b.ipynb": bad_code, "20_speed.ipynb": beside}) == []   # an engineering notebook: beside
    assert order_problems({"02_b.ipynb": bad_code, "13_c.ipynb": beside}) != []       # a course notebook: not


# the checks over the course ---------------------------------------------------------------------------------------
@lru_cache(None)
def _read(name: str): return nbformat.read(NBS / name, as_version=4)

@pytest.mark.parametrize("name", COURSE)
def test_names_its_paper_section(name): assert paper_problems(_read(name)) == [], name

@pytest.mark.parametrize("name", COURSE)
def test_has_a_figure(name): assert figure_problems(_read(name)) == [], name

@pytest.mark.parametrize("name", NOTEBOOKS)
def test_math_renders(name): assert math_problems(_read(name)) == [], name

def test_no_name_before_its_notebook():
    assert order_problems({n: _read(n) for n in NOTEBOOKS}) == []


def test_docs_static_math_check():
    "tools/check_docs.py also checks the built pages' math without a browser: raw TeX left over, control characters."
    from script_module import load_script
    cd = load_script("tools/check_docs.py")
    ok = '<math><semantics><mn>1</mn><annotation encoding="application/x-tex">\\frac{1}{2}</annotation></semantics></math>'
    assert cd.static_math_problems(ok, "a.html") == []
    raw = '<p>a <span class="math inline">$\\fracc{1}{2}$</span></p>'
    assert "unrendered" in cd.static_math_problems(raw, "a.html")[0]
    lost = '<annotation encoding="application/x-tex">&#12;rac{1}{n}</annotation>'
    assert "control character" in cd.static_math_problems(lost, "a.html")[0]


def test_the_index_module_table_is_the_map():
    "The index's table of notebooks names every notebook once, in the order of the files (the course's order)."
    index = "\n".join(c.source for c in _read("index.ipynb").cells if c.cell_type == "markdown")
    rows = re.findall(r"^\| `(\w+)` \|", index, re.M)
    assert rows == [n[:-len(".ipynb")] for n in COURSE], rows
