"""Build the documentation site into docs/ without Quarto.

Users with Quarto run `nbdev-docs`, which renders the same processed notebooks. Quarto cannot be
installed on our CI machines, so this script renders them with tools from the package registries:

1. `nbdev-proc-nbs` processes the notebooks exactly as for Quarto (hidden cells dropped, `show_doc`
   rendered, front matter from the title cell) into `_proc/`;
2. nbconvert turns each processed notebook, with the outputs committed in it, into Markdown
   (figures extracted to files);
3. pandoc turns the Markdown into HTML with MathML equations, which browsers render natively, so the
   site needs no JavaScript math library and no network;
4. each page is wrapped in one template with the sidebar in the course's reading order: the index, then the
   notebooks in the order of the index's map (the course, then the engineering beside it), then the Markdown pages
   (`nbs/*.md`, `CONTRIBUTING.md`, `CHANGELOG.md`).

    python tools/build_docs.py [--out docs]
    python tools/build_docs.py --sidebar     # write nbs/sidebar.yml, the same order for nbdev-docs (Quarto)
"""
import argparse
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import nbformat
import yaml
from nbconvert import MarkdownExporter
from nbconvert.preprocessors import TagRemovePreprocessor

ROOT = Path(__file__).resolve().parents[1]

PAGE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{plain_title} – longdancediff</title>
<link rel="stylesheet" href="site.css">
</head><body>
<nav class="sidebar"><a class="brand" href="index.html">longdancediff</a>
<ul>{nav}</ul>
<p class="small">LongDanceDiff, re-implemented as literate notebooks. Source: the notebooks in <code>nbs/</code>.</p>
</nav>
<main>
<header><h1 class="title">{title}</h1>{description}</header>
{body}
<footer class="pager">{pager}</footer>
</main>
<script>
// Self-check read by tools/check_docs.py: did every figure load and every equation render?
window.addEventListener("load", () => {{
  const imgs = [...document.images], maths = [...document.querySelectorAll("math")];
  // an equation is rendered when it takes up space; an inline one split over two lines has several boxes
  const shown = m => [m, ...m.querySelectorAll("*")].some(e => [...e.getClientRects()].some(b => b.width > 0 && b.height > 0));
  const r = {{title: document.title, images: imgs.length,
             images_ok: imgs.filter(i => i.complete && i.naturalWidth > 0).length,
             math: maths.length, math_ok: maths.filter(shown).length,
             math_bad: maths.filter(m => !shown(m)).slice(0, 5).map(m => m.textContent.slice(0, 60)),
             raw_tex: /\\$\\$|\\\\frac|\\\\mathcal/.test(document.querySelector("main").innerText)}};
  const el = document.createElement("script"); el.type = "application/json"; el.id = "ldd-check";
  el.textContent = JSON.stringify(r); document.body.appendChild(el);
}});
</script>
</body></html>
"""

CSS = """
body { margin: 0; font-family: "DejaVu Sans", system-ui, sans-serif; line-height: 1.55; color: #222; display: flex; }
nav.sidebar { width: 250px; min-width: 250px; height: 100vh; position: sticky; top: 0; overflow-y: auto;
  background: #f6f7f9; border-right: 1px solid #ddd; padding: 1em; box-sizing: border-box; font-size: 0.9em; }
nav.sidebar a.brand { font-weight: bold; font-size: 1.2em; text-decoration: none; color: #224; }
nav.sidebar ul { list-style: none; padding-left: 0; } nav.sidebar li { margin: 0.35em 0; }
nav.sidebar li.current a { font-weight: bold; } nav .small, .small { color: #666; font-size: 0.85em; }
main { flex: 1; min-width: 0; max-width: 920px; padding: 1.5em 3em; box-sizing: border-box; }
h1.title { font-size: 2em; margin-bottom: 0.2em; }
header .description { color: #555; font-size: 1.1em; margin-top: -0.5em; }
a { color: #1a5fb4; } img { max-width: 100%; }
pre { background: #f4f4f4; padding: 0.7em; overflow-x: auto; border-radius: 4px; font-size: 0.88em; max-width: 100%;
  white-space: pre-wrap; overflow-wrap: anywhere; }
pre code { white-space: inherit; }
code { font-family: "DejaVu Sans Mono", monospace; font-size: 0.92em; overflow-wrap: anywhere; }
nav.sidebar li.section { margin-top: 1.1em; font-size: 0.8em; text-transform: uppercase; letter-spacing: 0.05em; color: #667; }
table { border-collapse: collapse; margin: 1em 0; } th, td { border: 1px solid #ccc; padding: 0.3em 0.6em; }
blockquote { color: #555; border-left: 4px solid #ddd; margin-left: 0; padding-left: 1em; }
math[display="block"] { margin: 0.8em 0; overflow-x: auto; }
footer.pager { margin-top: 3em; border-top: 1px solid #ddd; padding-top: 1em; display: flex; justify-content: space-between; }
"""


def proc_notebooks() -> Path:
    """Run nbdev's own processing (what Quarto would render) into _proc/.

    This is what `nbdev-proc-nbs` does, minus its first step: when Quarto is missing, that command
    tries to download and install it, which cannot work here and is not wanted in CI."""
    import os
    from nbdev.config import get_config
    from nbdev.quarto import refresh_quarto_yml, nbdev_sidebar
    from nbdev.serve import proc_nbs
    os.chdir(ROOT)
    cfg = get_config()
    refresh_quarto_yml()
    nbdev_sidebar.__wrapped__(path=cfg.nbs_path)
    return Path(proc_nbs(cfg.nbs_path, n_workers=2))


def front_matter(nb) -> dict:
    "The YAML front matter nbdev puts in the first raw cell (title, description, output-file)."
    for c in nb.cells:
        if c.cell_type == "raw" and c.source.startswith("---"):
            return yaml.safe_load(c.source.strip().strip("-")) or {}
    return {}


def load_nb(path: Path):
    "Read a processed notebook, dropping the cell metadata nbformat's schema rejects."
    d = json.loads(path.read_text())
    for c in d["cells"]:
        c.get("metadata", {}).pop("execution", None)
        if c["cell_type"] == "code":
            # Quarto reads and removes the `#| option` lines at the top of a cell; so do we
            src = "".join(c["source"]).splitlines(True)
            opts = {}
            while src and src[0].startswith("#|"):
                k, _, v = src.pop(0)[2:].partition(":"); opts[k.strip()] = v.strip()
            c["source"] = "".join(src)
            if opts.get("echo") == "false":      # e.g. nbdev's show_doc cells: output only
                c.setdefault("metadata", {}).setdefault("tags", []).append("remove_input")
        for o in c.get("outputs", []):
            data = o.get("data", {})
            if "text/html" in data:
                # hand HTML outputs (tables, videos) to pandoc as a raw block, so that it does not re-wrap
                # their lines into paragraphs and break the markup
                html = "".join(data.pop("text/html"))
                data.pop("text/markdown", None)
                data["text/markdown"] = "\n```{=html}\n" + html.replace("```", "&#96;&#96;&#96;") + "\n```\n"
    d.setdefault("metadata", {})["language_info"] = {"name": "python"}
    return nbformat.reads(json.dumps(d), as_version=4)


def page_name(path: Path, fm: dict) -> str:
    return Path(fm.get("output-file") or (path.stem + ".html")).with_suffix(".html").name


def repo_url() -> str:
    "The repository's web address (nbdev.yml's `repo-url`), for links to files that are not pages of the site."
    cfg = yaml.safe_load((ROOT / "nbs" / "nbdev.yml").read_text())
    return cfg["website"]["repo-url"].rstrip("/") + "/blob/" + cfg["website"].get("repo-branch", "main")


def fix_links(md: str, names: dict, src_dir: str = "nbs") -> str:
    """Relative links of a page whose source lies in `src_dir` (relative to the root): a link to another page's source
    (`02_data.ipynb#x`, `speed.md`, `../CHANGELOG.md`) points at the rendered page, a link to another file of the
    repository (`../benchmarks/README.md`) at that file on the repository's site; figures and anything else stay."""
    def sub(m):
        target, frag = m.group(1), m.group(2) or ""
        if target in names: return f"]({names[target]}{frag})"
        path = (ROOT / src_dir / target).resolve()
        if not path.is_relative_to(ROOT) or not path.exists(): return m.group(0)
        rel = path.relative_to(ROOT).as_posix()
        if rel in names: return f"]({names[rel]}{frag})"
        if rel.startswith("nbs/images/"): return m.group(0)
        return f"]({repo_url()}/{rel}{frag})"
    return re.sub(r"\]\((?:\./)?((?![a-z]+:|#)[^)\s#]+)(#[\w-]+)?\)", sub, md)


def index_map(nb) -> list[tuple[str, list[str]]]:
    """The map of notebook `nb` (the index): `(heading, [notebook stems])` for each `##` section that holds a table of
    notebooks, rows in the table's order. The sidebar follows it."""
    text = "\n".join(c.source for c in nb.cells if c.cell_type == "markdown")
    out = []
    for sec in re.split(r"^## ", text, flags=re.M)[1:]:
        rows = re.findall(r"^\| `(\w+)` \|", sec, re.M)
        if rows: out.append((sec.split("\n", 1)[0].strip(), rows))
    return out


def sidebar_yml(nbs: Path = ROOT / "nbs") -> str:
    """Quarto's sidebar (`nbs/sidebar.yml`, read by `nbdev-docs`) in the same order as this site's: the index, a section
    for each table of the index's map, the other notebooks and the Markdown pages of nbs/ under "More"."""
    index = nbformat.read(nbs / "index.ipynb", as_version=4)
    contents, seen = ["index.ipynb"], {"index"}
    for head, stems in index_map(index):
        names = [f"{s}.ipynb" for s in stems if (nbs / f"{s}.ipynb").exists() and s not in seen]
        seen.update(stems)
        if names: contents.append({"section": head, "contents": names})
    more = [p.name for p in sorted(nbs.glob("*.ipynb")) if p.stem not in seen] + [p.name for p in sorted(nbs.glob("*.md"))]
    if more: contents.append({"section": "More", "contents": more})
    return yaml.safe_dump({"website": {"sidebar": {"contents": contents}}}, sort_keys=False, width=120)


EXTRA_PAGES = ("CONTRIBUTING.md", "CHANGELOG.md")   # pages from Markdown files at the root, after those of nbs/*.md


def markdown_page(path: Path) -> tuple[dict, object]:
    "A Markdown page as `(front matter, notebook of one markdown cell)`: its YAML header, or its `# ` title, is the front matter."
    text, fm = path.read_text(), {}
    m = re.match(r"---\n(.*?)\n---\n", text, re.S)
    if m: fm, text = yaml.safe_load(m.group(1)) or {}, text[m.end():]
    t = re.match(r"\s*# (.+)\n", text)
    if t and "title" not in fm: fm["title"], text = t.group(1).strip(), text[t.end():]
    return fm, nbformat.v4.new_notebook(cells=[nbformat.v4.new_markdown_cell(text)], metadata={"language_info": {"name": "python"}})


def to_html(md: str) -> str:
    r = subprocess.run(["pandoc", "--from", "markdown+tex_math_dollars+raw_html-implicit_figures", "--to", "html5",
                        "--mathml", "--highlight-style", "pygments"],
                       input=md, capture_output=True, text=True, check=True)
    return r.stdout


# colours for pandoc's syntax-highlighting token classes
HIGHLIGHT_CSS = """
code span.kw, code span.cf, code span.im { color: #007020; font-weight: bold; } code span.dt { color: #902000; }
code span.dv, code span.bn, code span.fl { color: #40a070; } code span.st, code span.vs, code span.ss { color: #4070a0; }
code span.co { color: #60a0b0; font-style: italic; } code span.fu { color: #06287e; } code span.bu { color: #007020; }
code span.op { color: #666; } code span.at { color: #7d9029; } code span.va { color: #19177c; }
pre > code.sourceCode > span { display: inline; } div.sourceCode { margin: 0.6em 0; }
"""


def inline_md(text: str) -> str:
    "Titles and descriptions are Markdown too: escape them and render `code` and *emphasis*."
    import html
    t = html.escape(str(text), quote=False)
    t = re.sub(r"`([^`]+)`", r"<code>\1</code>", t)
    return re.sub(r"(?<![*\w])\*([^*]+)\*(?![*\w])", r"<em>\1</em>", t)


KEEP = ("README.md",)   # files of the output folder that are tracked in git: a rebuild leaves them as they are


def ordered_pages(proc: Path) -> list[dict]:
    """Every page, in the sidebar's order: the index, the notebooks of its map in the map's order (each section's first
    page carries the section's heading), the other notebooks, then the Markdown pages."""
    nbs = {p.stem: (p, load_nb(p)) for p in sorted(proc.glob("*.ipynb"))}
    sections = index_map(nbs["index"][1]) if "index" in nbs else []
    order, label = ["index"], {}
    for head, stems in sections:
        stems = [s for s in stems if s in nbs and s not in order]
        if stems: label[stems[0]] = head
        order += stems
    rest = [s for s in nbs if s not in order]
    if rest: label.setdefault(rest[0], "More")
    pages = []
    for stem in order + rest:
        p, nb = nbs[stem]
        fm = front_matter(nb)
        pages.append(dict(src=p.name, src_dir="nbs", nb=nb, fm=fm, out=page_name(p, fm), label=label.get(stem)))
    extras = sorted((ROOT / "nbs").glob("*.md")) + [ROOT / n for n in EXTRA_PAGES if (ROOT / n).is_file()]
    for k, path in enumerate(extras):
        fm, nb = markdown_page(path)
        src = path.relative_to(ROOT).as_posix()
        pages.append(dict(src=src, src_dir=path.parent.relative_to(ROOT).as_posix() or ".", nb=nb, fm=fm,
                          out=page_name(path, fm).lower(), label="More" if k == 0 and not rest else None))
    for pg in pages:
        pg["title"] = inline_md(pg["fm"].get("title") or Path(pg["src"]).stem)
        pg["description"] = inline_md(pg["fm"].get("description", ""))
    return pages


def build(out: Path) -> list[dict]:
    proc = proc_notebooks()
    pages = ordered_pages(proc)
    # a page is named by its source as a link from nbs/ writes it (`02_data.ipynb`, `speed.md`) and from the root
    names = {pg["src"]: pg["out"] for pg in pages}
    names.update({f"nbs/{pg['src']}": pg["out"] for pg in pages if pg["src_dir"] == "nbs"})
    kept = {n: (out / n).read_bytes() for n in KEEP if (out / n).is_file()}   # the folder's tracked files
    if out.exists(): shutil.rmtree(out)
    out.mkdir(parents=True)
    for n, data in kept.items(): (out / n).write_bytes(data)
    for extra in (proc / "images",):
        if extra.exists(): shutil.copytree(extra, out / extra.name)
    (out / "site.css").write_text(CSS + HIGHLIGHT_CSS)
    exporter = MarkdownExporter()
    exporter.register_preprocessor(TagRemovePreprocessor(remove_input_tags={"remove_input"}, enabled=True), enabled=True)
    manifest = []
    for i, pg in enumerate(pages):
        nb = pg["nb"]
        nb.cells = [c for c in nb.cells if not (c.cell_type == "raw" and c.source.startswith("---"))]
        stem = Path(pg["out"]).stem
        md, res = exporter.from_notebook_node(nb, resources={"output_files_dir": f"{stem}_files"})
        for name, data in res.get("outputs", {}).items():
            f = out / name; f.parent.mkdir(parents=True, exist_ok=True); f.write_bytes(data)
        local = {k.removeprefix(f"{pg['src_dir']}/"): v for k, v in names.items()} if pg["src_dir"] != "." else names
        body = to_html(fix_links(md, {**names, **local}, pg["src_dir"]))
        nav = "".join((f'<li class="section">{q["label"]}</li>' if q["label"] else "")
                      + f'<li class="{"current" if q is pg else ""}"><a href="{q["out"]}">{q["title"]}</a></li>' for q in pages)
        prev = f'<a href="{pages[i-1]["out"]}">← {pages[i-1]["title"]}</a>' if i > 0 else "<span></span>"
        nxt = f'<a href="{pages[i+1]["out"]}">{pages[i+1]["title"]} →</a>' if i + 1 < len(pages) else "<span></span>"
        desc = f'<p class="description">{pg["description"]}</p>' if pg["description"] else ""
        (out / pg["out"]).write_text(PAGE.format(title=pg["title"], plain_title=re.sub(r"<[^>]+>", "", pg["title"]), description=desc, nav=nav, body=body, pager=prev + nxt))
        manifest.append(dict(page=pg["out"], notebook=pg["src"], title=pg["title"],
                             images=body.count("<img"), math=body.count("<math")))
    (out / "manifest.json").write_text(json.dumps(manifest, indent=1))
    return manifest


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="docs", help="output folder (default: docs)")
    ap.add_argument("--sidebar", action="store_true", help="only write nbs/sidebar.yml (Quarto's sidebar) from the index's map")
    a = ap.parse_args(argv)
    if a.sidebar:
        (ROOT / "nbs" / "sidebar.yml").write_text(sidebar_yml())
        return print("wrote nbs/sidebar.yml")
    manifest = build(ROOT / a.out)
    for m in manifest:
        print(f"{m['page']:28s} {m['images']:3d} figures {m['math']:4d} equations  ({m['title']})")
    print(f"built {len(manifest)} pages into {a.out}/")


if __name__ == "__main__":
    sys.exit(main())
