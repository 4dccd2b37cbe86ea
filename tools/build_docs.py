"""Build the documentation site into docs/ without Quarto.

Users with Quarto run `nbdev-docs`, which renders the same processed notebooks. Quarto cannot be
installed on our CI machines, so this script renders them with tools from the package registries:

1. `nbdev-proc-nbs` processes the notebooks exactly as for Quarto (hidden cells dropped, `show_doc`
   rendered, front matter from the title cell) into `_proc/`;
2. nbconvert turns each processed notebook, with the outputs committed in it, into Markdown
   (figures extracted to files);
3. pandoc turns the Markdown into HTML with MathML equations, which browsers render natively, so the
   site needs no JavaScript math library and no network;
4. each page is wrapped in one template with the sidebar in the notebooks' (the paper's) order.

    python tools/build_docs.py [--out docs]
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
pre { background: #f4f4f4; padding: 0.7em; overflow-x: auto; border-radius: 4px; font-size: 0.88em; }
code { font-family: "DejaVu Sans Mono", monospace; font-size: 0.92em; }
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


def fix_links(md: str, names: dict) -> str:
    "Links between notebooks (`02_data.ipynb#x`) point at the rendered pages."
    def sub(m):
        target = names.get(m.group(1))
        return f"]({target}{m.group(2) or ''})" if target else m.group(0)
    return re.sub(r"\]\((?:\./)?([\w.-]+\.ipynb)(#[\w-]+)?\)", sub, md)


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


def build(out: Path) -> list[dict]:
    proc = proc_notebooks()
    paths = sorted(proc.glob("*.ipynb"), key=lambda p: (p.stem != "index", p.stem))
    nbs = [(p, load_nb(p)) for p in paths]
    pages = []
    for p, nb in nbs:
        fm = front_matter(nb)
        pages.append(dict(src=p.name, nb=nb, title=inline_md(fm.get("title") or p.stem),
                          description=inline_md(fm.get("description", "")),
                          out=page_name(p, fm)))
    names = {pg["src"]: pg["out"] for pg in pages}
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
        body = to_html(fix_links(md, names))
        nav = "".join(f'<li class="{"current" if q is pg else ""}"><a href="{q["out"]}">{q["title"]}</a></li>' for q in pages)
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
    a = ap.parse_args(argv)
    manifest = build(ROOT / a.out)
    for m in manifest:
        print(f"{m['page']:28s} {m['images']:3d} figures {m['math']:4d} equations  ({m['title']})")
    print(f"built {len(manifest)} pages into {a.out}/")


if __name__ == "__main__":
    sys.exit(main())
