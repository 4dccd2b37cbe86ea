"""Check the built site in headless Chromium: every page loads, no internal link is broken, every equation
is rendered (also checked statically: no math left as raw TeX, no control character where a backslash
was), every figure appears; save a screenshot of the index page.

    python tools/check_docs.py docs        # exit 1 on any problem
"""
import json
import re
import shutil
import subprocess
import sys
import tempfile
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import unquote, urlparse

FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
         "--disable-component-update", "--no-first-run", "--disable-sync", "--disable-quic",
         "--allow-file-access-from-files"]


def chromium() -> str:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        if shutil.which(name): return shutil.which(name)
    sys.exit("check_docs: no chromium found (apt-get install chromium)")


class Links(HTMLParser):
    "Collects link targets and element ids of one page."
    def __init__(self):
        super().__init__(); self.refs, self.ids = [], set()
    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if "id" in a: self.ids.add(a["id"])
        if tag == "a" and "name" in a: self.ids.add(a["name"])
        for k in ("href", "src"):
            if a.get(k) and not (tag == "link" and k == "href" and a.get("rel") != "stylesheet"):
                self.refs.append(a[k])


def parse(path: Path) -> Links:
    p = Links(); p.feed(path.read_text()); return p


def check_links(site: Path, pages: list[Path]) -> list[str]:
    parsed = {p.resolve(): parse(p) for p in pages}
    bad, n = [], 0
    for page, links in parsed.items():
        for ref in links.refs:
            u = urlparse(ref)
            if u.scheme in ("http", "https", "mailto", "data") or u.netloc: continue
            n += 1
            target = (page.parent / unquote(u.path)).resolve() if u.path else page
            if not target.exists():
                bad.append(f"{page.name}: broken link {ref!r} (no file {target.relative_to(site.resolve()) if target.is_relative_to(site.resolve()) else target})")
            elif u.fragment and target.suffix == ".html":
                ids = parsed[target].ids if target in parsed else parse(target).ids
                if u.fragment not in ids: bad.append(f"{page.name}: broken anchor {ref!r}")
    print(f"links: {n} internal links checked, {len(bad)} broken")
    return bad


def browser_report(exe: str, page: Path, profile: str) -> dict:
    r = subprocess.run([exe, *FLAGS, f"--user-data-dir={profile}", "--virtual-time-budget=10000", "--dump-dom",
                        page.resolve().as_uri()], capture_output=True, text=True, timeout=120)
    m = re.search(r'<script type="application/json" id="ldd-check">(.*?)</script>', r.stdout, re.S)
    if not m: return {"error": f"page did not finish loading (chromium exit {r.returncode}) {r.stderr[-300:]}"}
    return json.loads(m.group(1))


RAW_MATH_RE = re.compile(r'<span class="math (?:inline|display)">(.*?)</span>', re.S)
TEX_RE = re.compile(r'<annotation encoding="application/x-tex">(.*?)</annotation>', re.S)
CONTROL_RE = re.compile(r"[\x00-\x09\x0b\x0c\x0e-\x1f]|&#(?:[0-9]|1[124-9]|2[0-9]|3[01]);|&#x(?:[0-9bcef]|1[0-9a-f]);", re.I)


def static_math_problems(html_text: str, page: str) -> list[str]:
    """Math that pandoc could not convert (left as raw TeX in a `math` span) and TeX sources holding a control
    character where a backslash was (a Python string that turned `\\frac` into a form feed and `rac`)."""
    out = [f"{page}: pandoc left this math unrendered: {m.strip()[:60]!r}" for m in RAW_MATH_RE.findall(html_text)]
    for tex in TEX_RE.findall(html_text):
        if CONTROL_RE.search(tex): out.append(f"{page}: a control character in the equation {tex[:60]!r} (a lost backslash?)")
    return out


def main(argv):
    site = Path(argv[0] if argv else "docs")
    pages = sorted(site.glob("*.html"))
    if not pages: sys.exit(f"check_docs: no pages in {site}/")
    manifest = {m["page"]: m for m in json.loads((site / "manifest.json").read_text())}
    exe, problems = chromium(), check_links(site, pages)
    for page in pages: problems += static_math_problems(page.read_text(), page.name)
    with tempfile.TemporaryDirectory() as profile:
        for page in pages:
            r = browser_report(exe, page, profile)
            exp = manifest.get(page.name, {})
            if "error" in r: problems.append(f"{page.name}: {r['error']}"); continue
            if r["images_ok"] != r["images"]: problems.append(f"{page.name}: {r['images'] - r['images_ok']} of {r['images']} figures did not load")
            if r["math_ok"] != r["math"]: problems.append(f"{page.name}: {r['math'] - r['math_ok']} of {r['math']} equations not rendered: {r.get('math_bad')}")
            if r["math"] < exp.get("math", 0): problems.append(f"{page.name}: expected {exp['math']} equations, the browser shows {r['math']}")
            if r["raw_tex"]: problems.append(f"{page.name}: raw TeX is visible in the text")
            print(f"{page.name:28s} loads; {r['images_ok']}/{r['images']} figures, {r['math_ok']}/{r['math']} equations")
        shot = site / "screenshot-index.png"
        subprocess.run([exe, *FLAGS, f"--user-data-dir={profile}", "--window-size=1280,1600", "--hide-scrollbars",
                        f"--screenshot={shot.resolve()}", (site / "index.html").resolve().as_uri()],
                       capture_output=True, timeout=120)
        if not shot.exists() or shot.stat().st_size < 10_000: problems.append("no screenshot of the index page was written")
        else: print(f"screenshot: {shot}")
    for p in problems: print("PROBLEM:", p)
    print(f"docs check: {len(pages)} pages, {len(problems)} problems")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
