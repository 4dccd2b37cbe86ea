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
(e) **Pointers.** Where prose (markdown, or a comment in code) says which notebook or module a name lives in, that
    notebook defines it: "`music_span` (`02e_windows`)", "`02e_windows` (`music_span`)", "the `Config` of
    `03a_config`", "`02d_dance`'s `Dance`", "the toy dataset (`02b_toy`)" (a few phrases stand for the name that is
    their home, `CONCEPTS`); and every name a "What we have now" bullet opens with is defined by that notebook.
    Only names the package exports are checked, so a parameter or a command's name in backticks is not a pointer.
(f) **Readable exported code.** No exported cell over 60 lines, no exported line over 120 characters, no `;`
    chaining statements in exported code. The notebooks that break a rule today are listed with their count
    (`STYLE_DEBT`): a count may only shrink, and no other notebook may break the rule.
The index's tables of notebooks are the map: every notebook once, with the module it exports, in reading order.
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


# (e) every pointer names the right notebook ---------------------------------------------------------------------
def _top_names(nb) -> set:
    "Every name notebook `nb` defines at the top level of a code cell (exported or not; imports do not count)."
    names = set()
    for c in nb.cells:
        tree = _parse(c.source) if c.cell_type == "code" else None
        for node in (tree.body if tree else []):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)): names.add(node.name)
            elif isinstance(node, (ast.Assign, ast.AnnAssign)):
                for t in (node.targets if isinstance(node, ast.Assign) else [node.target]):
                    names.update(n.id for n in ast.walk(t) if isinstance(n, ast.Name))
    return names

def _module_of(nb):
    "The module notebook `nb` exports (its `#| default_exp`), or None."
    for c in nb.cells:
        m = re.search(r"^#\|\s*default_exp\s+(\S+)", c.source, re.M) if c.cell_type == "code" else None
        if m: return m.group(1)

# things the prose names by a phrase rather than by a name, and the name that is their home
CONCEPTS = {"toy dataset": "make_toy_dataset", "synthesizer": "synth_music", "AIST++ parser": "load_aist_motion",
            "AIST++ pickle parser": "load_aist_motion", "restricted unpickler": "safe_pickle_load",
            "reader of split and ignore lists": "read_names", "presets": "PRESETS", "named configurations": "PRESETS",
            "40 test pieces": "DEFAULT_SPLITS"}
_SPAN = r"`[A-Za-z_][\w.]*(?:\([^`]*\))?`"                               # a code span that starts with a name
_SPANS = rf"{_SPAN}(?:(?:,\s*|,?\s+and\s+|\s*/\s*){_SPAN})*"             # `a`, `b` and `c`
_REF = r"`(?P<ref>[\w.]+)`"                                             # a notebook (`02e_windows`) or a module (`windows`)
_CONCEPT = "|".join(re.escape(k) for k in sorted(CONCEPTS, key=len, reverse=True))
_MOD = r"the (?P<mod>\w+) module's\s+"                                   # the data module's ...
POINTER_RES = [
    re.compile(rf"(?P<names>{_SPANS})(?:\s+[a-z]+)?\s*\((?:defined in\s+|see\s+)?{_REF}[;:,)\s]"),   # `name` (`NB`)
    re.compile(rf"(?P<names>{_SPANS})\s+(?:of|in|defined in)\s+(?:notebook\s+)?{_REF}"),     # the `Name` of `NB`
    re.compile(rf"(?:{_REF}'s|{_MOD})\s*(?P<names>{_SPAN})"),                               # `NB`'s `name`
    re.compile(rf"{_REF}\s+\((?P<parens>[^()]*(?:\([^()]*\)[^()]*)*)\)"),                   # `NB` (`name`, ...; `name2`)
    re.compile(rf"(?P<concept>{_CONCEPT})\s+(?:\((?:defined in\s+)?|of\s+|in\s+){_REF}"),     # toy dataset (`NB`)
    re.compile(rf"(?:{_REF}(?:'s\s+|\s+\((?:[^()`]*?,\s*(?:and\s+)?)?(?:the\s+)?)|{_MOD})(?P<concept>{_CONCEPT})\b"),
]

def _pointer_texts(nb):
    "`(cell, text)` of the prose of `nb`: its markdown without fenced code, and the comments of its code cells."
    for i, c in enumerate(nb.cells):
        if c.cell_type == "markdown": yield i, re.sub(r"```.*?```", "", c.source, flags=re.S)
        elif c.cell_type == "code":
            try: toks = list(tokenize.generate_tokens(io.StringIO(c.source).readline))
            except (tokenize.TokenError, IndentationError, SyntaxError): continue
            comments = [t.string for t in toks if t.type == tokenize.COMMENT and not t.string.startswith("#|")]
            if comments: yield i, "\n".join(comments)

def pointers(nb) -> list[tuple[int, str, str]]:
    "`(cell, name, notebook or module)` for every place the prose of `nb` says where a name is defined."
    out = []
    for i, text in _pointer_texts(nb):
        for para in re.split(r"\n\s*\n|\n(?=\s*\|)", text):         # paragraphs, and table rows one by one
            para = " ".join(para.split())
            for rx in POINTER_RES:
                for m in rx.finditer(para):
                    d = m.groupdict()
                    if d.get("concept"): names = [CONCEPTS[d["concept"]]]
                    elif d.get("parens") is not None:        # the names that open the parenthesis or one of its clauses
                        names = re.findall(r"(?:^|[;,]\s*)`([A-Za-z_]\w*)", d["parens"].strip())
                    else: names = re.findall(r"`([A-Za-z_]\w*)", d["names"])
                    ref = d.get("ref") or d.get("mod")
                    out += [(i, n, ref.removeprefix("longdancediff.")) for n in names]
    return out

def summary_names(nb) -> list[tuple[int, str]]:
    "`(cell, name)` for the names a bullet of the notebook's 'What we have now' summary starts with (before its colon)."
    out = []
    for i, c in enumerate(nb.cells):
        if c.cell_type != "markdown" or not re.match(r"\s*## What we have now", c.source): continue
        body = re.split(r"\n## ", c.source.split("\n", 1)[1])[0]
        for bullet in re.split(r"\n(?=\* )", body):
            if not bullet.startswith("* ") or re.search(r"re-export", bullet): continue
            m = re.match(rf"\* (?P<names>{_SPANS}):\s", bullet)      # a bullet that opens with the names it is about
            if m: out += [(i, n) for n in re.findall(r"`([A-Za-z_]\w*)", m.group("names"))]
    return out

def pointer_problems(nbs: dict) -> list[str]:
    """For `{notebook name: notebook}`: every place whose prose says a name lives in a notebook (or module) that does not
    define it, and every name a notebook's summary lists that the notebook does not define. Only names the package
    exports are checked (a parameter or a word in backticks is not a pointer)."""
    stems = {Path(n).stem: nb for n, nb in nbs.items()}
    defines = {s: _top_names(nb) for s, nb in stems.items()}
    modules = {m: s for s, nb in stems.items() if (m := _module_of(nb))}
    exported = {}
    for s, nb in stems.items():
        for n in defined_names(nb): exported.setdefault(n, []).append(s)
    out = []
    for s, nb in stems.items():
        for i, name, ref in sorted(set(pointers(nb))):
            home = ref if ref in stems else modules.get(ref)
            if home is None or name not in exported or name in defines[home]: continue
            where = ", ".join(f"`{h}`" for h in exported[name])
            out.append(f"{s} cell {i}: `{name}` is said to be in `{ref}`, which does not define it (it is in {where})")
        for i, name in sorted(set(summary_names(nb))):
            if name in exported and name not in defines[s]:
                out.append(f"{s} cell {i}: the summary lists `{name}`, which this notebook does not define (it is in "
                           + ", ".join(f"`{h}`" for h in exported[name]) + ")")
    return out


# (f) readable exported code ---------------------------------------------------------------------------------------
MAX_CELL_LINES, MAX_LINE_CHARS = 60, 120

def _exported_cells(nb):
    "`(cell index, source without its `#|` lines)` for every cell of `nb` whose code goes into the package."
    for i, c in enumerate(nb.cells):
        if c.cell_type == "code" and _directives(c.source) & {"export", "exports", "exporti"}:
            yield i, "\n".join(l for l in c.source.splitlines() if not l.startswith("#|"))

def _semicolon_lines(src: str) -> set:
    "Line numbers (1-based) of `src` where a `;` chains statements (a `;` token, not one in a string or comment)."
    try: return {t.start[0] for t in tokenize.generate_tokens(io.StringIO(src).readline) if t.type == tokenize.OP and t.string == ";"}
    except (tokenize.TokenError, IndentationError, SyntaxError): return set()

def style_problems(nb) -> dict:
    "The readability debts of notebook `nb`'s exported code: `{'long cells': [..], 'long lines': [..], 'chained': [..]}`."
    out = {"long cells": [], "long lines": [], "chained": []}
    for i, src in _exported_cells(nb):
        lines = src.splitlines()
        if len(lines) > MAX_CELL_LINES: out["long cells"].append(f"cell {i}: {len(lines)} lines")
        out["long lines"] += [f"cell {i} line {k + 1}: {len(l)} characters" for k, l in enumerate(lines) if len(l) > MAX_LINE_CHARS]
        out["chained"] += [f"cell {i} line {k}: {lines[k - 1].strip()[:60]!r}" for k in sorted(_semicolon_lines(src))]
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


def test_pointer_check():
    home = _nb(new_code_cell("#| default_exp windows"), new_code_cell("#| export\ndef music_span(n): return n"))
    toy = _nb(new_code_cell("#| default_exp toy"), new_code_cell("#| export\ndef make_toy_dataset(out): return out"))
    ok = _nb(new_code_cell("#| default_exp data"),
             new_markdown_cell("`music_span` (`02e_windows`); `02e_windows` (`Normalizer`, `music_span`); the toy dataset "
                               "(`02b_toy`); `music_span` of `windows`; a `music_span` parameter in `02_data`, our own"),
             new_code_cell("x = 1   # music_span lives in 02e_windows"))
    nbs = {"02_data.ipynb": ok, "02b_toy.ipynb": toy, "02e_windows.ipynb": home}
    assert pointer_problems(nbs) == []
    stale = [new_markdown_cell(t) for t in ("`02_data` (`MotionRep`, the frame; `music_span`).", "the `music_span` of `02_data`",
                                            "`02_data`'s `music_span`", "the small toy dataset of `02_data`",
                                            "`music_span` (`data`)", "the data module's `music_span`")]
    for cell in stale:
        probs = pointer_problems({**nbs, "03_x.ipynb": _nb(cell)})
        assert len(probs) == 1 and "is said to be in" in probs[0] and "`02_data`" not in probs[0].split("(it is in")[1], (cell.source, probs)
    summary = _nb(new_markdown_cell("## What we have now\n\n* `music_span`: windows.\n* `Other`: ours.\n\n## Exercises\n\n* `music_span`: x"),
                  new_code_cell("#| export\nclass Other: pass"))
    assert pointer_problems({**nbs, "09_s.ipynb": summary}) == ["09_s cell 0: the summary lists `music_span`, which this notebook "
                                                                 "does not define (it is in `02e_windows`)"]

def test_style_check():
    long_cell = "#| export\n" + "\n".join(f"x{i} = {i}" for i in range(61))
    cells = [new_code_cell(long_cell), new_code_cell("#| export\ny = 1; z = 2\ns = 'a; b'   # c; d\n" + "w = 0" + " " * 120),
             new_code_cell("a = 1; b = 2" + " " * 130)]                     # not exported: not the package's code
    p = style_problems(_nb(*cells))
    assert p == {"long cells": ["cell 0: 61 lines"], "long lines": ["cell 1 line 3: 125 characters"],
                 "chained": ["cell 1 line 1: 'y = 1; z = 2'"]}, p
    assert style_problems(_nb(new_code_cell("#| export\ndef f(): return 1"))) == {"long cells": [], "long lines": [], "chained": []}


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


def test_pointers_name_the_right_notebook():
    assert pointer_problems({n: _read(n) for n in NOTEBOOKS}) == []


# What the exported code of each notebook owes the rules of (f) today: a count may only shrink (lower it when you
# shorten a cell, wrap a line or split a chained statement); a notebook that is not listed owes nothing.
STYLE_DEBT = {
    "long cells": {},
    "long lines": {},
    "chained": {},
}

@pytest.mark.parametrize("rule", list(STYLE_DEBT))
def test_exported_code_debt_only_shrinks(rule):
    over = {}
    for name in NOTEBOOKS:
        found = style_problems(_read(name))[rule]
        if len(found) > STYLE_DEBT[rule].get(name[:-len(".ipynb")], 0): over[name] = found
    assert over == {}, f"{rule}: more than STYLE_DEBT allows (the limits: {MAX_CELL_LINES} lines a cell, {MAX_LINE_CHARS} characters a line, no `;`): {over}"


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


def index_map_rows(nb) -> list[tuple[str, list[tuple[str, str]]]]:
    "The map of the index `nb`: `(section heading, [(notebook, module)])` for each `##` section holding a table of notebooks."
    text = "\n".join(c.source for c in nb.cells if c.cell_type == "markdown")
    out = []
    for sec in re.split(r"^## ", text, flags=re.M)[1:]:
        rows = re.findall(r"^\| `(\w+)` \| (`\w+`|none) \|", sec, re.M)
        if rows: out.append((sec.split("\n", 1)[0].strip(), [(n, m.strip("`")) for n, m in rows]))
    return out

def test_the_index_module_table_is_the_map():
    """The index's tables of notebooks (the course, then the engineering beside it) name every notebook once, each
    table in the order of the files, each row with the module its notebook exports; every module of the package
    has its row. The docs' sidebar follows the same tables (tools/build_docs.py)."""
    sections = index_map_rows(_read("index.ipynb"))
    assert [h for h, _ in sections][:2] == ["The course", "Beside the course: the engineering"], sections
    rows = [r for _, rs in sections for r in rs]
    assert sorted(n for n, _ in rows) == [n[:-len(".ipynb")] for n in COURSE], rows
    for head, rs in sections: assert [n for n, _ in rs] == sorted(n for n, _ in rs), (head, rs)
    for n, m in rows: assert m == (_module_of(_read(n + ".ipynb")) or "none"), (n, m)
    modules = {p.stem for p in (ROOT / "longdancediff").glob("*.py") if not p.stem.startswith("_")}
    assert modules == {m for _, m in rows if m != "none"}, modules ^ {m for _, m in rows}

def test_the_quarto_sidebar_follows_the_map():
    "nbdev-docs (Quarto) reads nbs/sidebar.yml: it is the one tools/build_docs.py writes from the index's map."
    from script_module import load_script
    bd = load_script("tools/build_docs.py")
    assert (NBS / "sidebar.yml").read_text() == bd.sidebar_yml(), "run: python tools/build_docs.py --sidebar"


def test_the_benchmarks_readme_is_their_index():
    """benchmarks/README.md has a row for every script of benchmarks/perf/ and benchmarks/experiments/ (by its path
    there) and names every file of benchmarks/results/."""
    text = (ROOT / "benchmarks" / "README.md").read_text()
    scripts = set(re.findall(r"^\| `((?:perf|experiments)/\w+\.py)` \|", text, re.M))
    there = {p.relative_to(ROOT / "benchmarks").as_posix() for p in (ROOT / "benchmarks").glob("*/*.py")}
    assert scripts == there, scripts ^ there
    results = ROOT / "benchmarks" / "results"
    named = set(re.findall(r"`([\w./-]+\.(?:json|png|txt|md))`", text))
    missing = [p.relative_to(results).as_posix() for p in results.rglob("*") if p.is_file()]
    assert [m for m in missing if m not in named] == []
