"""Self-contained HTML reports: one ``report.html`` beside a report's Markdown.

``arftc reproduce`` (``report.md``), ``arftc summarize`` / ``arftc campaign`` (``summary.md``)
and ``arftc tune`` (``summary.md``, ``history.png``, ``importance.png``) render the same
Markdown they write, with Python-Markdown, into one HTML file that a browser opens with no
network and no other file:

- every figure is embedded: an image (``![caption](figures/x.png)``) and a link to a local
  image (``[x.png](plots/x.png)``, as in a campaign summary) become base64 ``data:`` images;
  a figure file that is missing is named in the page, never fetched;
- every table is sortable: clicking a header sorts by that column (numbers by value, then
  text), a second click reverses; a few lines of inline JavaScript, no library;
- a Content-Security-Policy forbids every request but inline style, inline script and
  ``data:`` images, so the page cannot reach a network even if a report's text had a link
  to one (links stay clickable: they are navigation, not loads).
"""

from __future__ import annotations

import base64
import html
import mimetypes
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path

import markdown
from markdown.extensions import Extension
from markdown.treeprocessors import Treeprocessor

from .._version import __version__
from ..core.files import write_text_atomic

__all__ = ["IMAGE_SUFFIXES", "render_html", "write_html_report"]

#: Suffixes of local files embedded as images.
IMAGE_SUFFIXES = (".png", ".svg", ".jpg", ".jpeg", ".gif")

_CSP = "default-src 'none'; img-src data:; style-src 'unsafe-inline'; script-src 'unsafe-inline'"

_CSS = """
body{font:15px/1.5 system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;color:#1b1b1b;
 max-width:1100px;margin:2rem auto;padding:0 1.2rem}
h1{font-size:1.6rem;border-bottom:2px solid #0072B2;padding-bottom:.3rem}
h2{font-size:1.3rem;margin-top:2rem;border-bottom:1px solid #ddd}
h3{font-size:1.1rem}
code{background:#f3f3f3;padding:0 .25em;border-radius:3px;font-size:.92em}
pre{background:#f6f6f6;padding:.7em;overflow-x:auto}
pre code{background:none;padding:0}
table{border-collapse:collapse;margin:1em 0;font-size:.88em;display:block;overflow-x:auto}
th,td{border:1px solid #d0d0d0;padding:.25em .55em;vertical-align:top}
th{background:#eef3f8;cursor:pointer;user-select:none;white-space:nowrap}
th[aria-sort=ascending]::after{content:" \\25B2"}
th[aria-sort=descending]::after{content:" \\25BC"}
tr:nth-child(even) td{background:#fafafa}
img{max-width:100%;height:auto;border:1px solid #eee}
figure{margin:1em 0}
figcaption{font-size:.88em;color:#444}
.missing{color:#b00;font-style:italic}
footer{margin-top:3rem;font-size:.8em;color:#777;border-top:1px solid #ddd;padding-top:.5em}
"""

# Click a header: sort the body rows by that column, numbers (leading number of the cell) by
# value before text; a second click on the same header reverses. Stable (ties keep order).
_JS = """
(function(){
function num(s){var m=s.trim().match(/^[-+]?(\\d+\\.?\\d*|\\.\\d+)([eE][-+]?\\d+)?/);
 return m?parseFloat(m[0]):NaN;}
function cmp(a,b){var x=num(a),y=num(b);
 if(!isNaN(x)&&!isNaN(y))return x-y; if(!isNaN(x))return -1; if(!isNaN(y))return 1;
 return a.localeCompare(b);}
document.querySelectorAll("table.sortable").forEach(function(t){
 if(!t.tHead||!t.tBodies.length)return;
 Array.prototype.forEach.call(t.tHead.rows[0].cells,function(th,i){
  th.tabIndex=0; th.setAttribute("aria-sort","none"); th.title="click to sort";
  function go(){var dir=th.getAttribute("aria-sort")==="ascending"?-1:1;
   Array.prototype.forEach.call(t.tHead.rows[0].cells,function(h){h.setAttribute("aria-sort","none");});
   th.setAttribute("aria-sort",dir>0?"ascending":"descending");
   var body=t.tBodies[0], rows=Array.prototype.slice.call(body.rows).map(function(r,k){return [r,k];});
   rows.sort(function(p,q){var c=cmp(p[0].cells[i]?p[0].cells[i].textContent:"",
    q[0].cells[i]?q[0].cells[i].textContent:""); return dir*c||p[1]-q[1];});
   rows.forEach(function(p){body.appendChild(p[0]);});}
  th.addEventListener("click",go);
  th.addEventListener("keydown",function(e){if(e.key==="Enter")go();});
 });
});
})();
"""


def _data_uri(path: Path) -> str:
    mime = mimetypes.guess_type(path.name)[0] or "application/octet-stream"
    if path.suffix.lower() == ".svg":
        mime = "image/svg+xml"
    return f"data:{mime};base64," + base64.b64encode(path.read_bytes()).decode("ascii")


def _is_url(ref: str | None) -> bool:
    return not ref or "://" in ref or ref.startswith(("#", "data:", "mailto:"))


def _local(base: Path, ref: str | None) -> Path | None:
    """The file ``ref`` names under ``base``; None for a URL, an anchor or a path outside it."""
    if _is_url(ref):
        return None
    assert ref is not None
    p = (base / ref.split("#")[0].split("?")[0]).resolve()
    root = base.resolve()
    return p if root in p.parents else None


class _Embed(Treeprocessor):
    """Embed local images, turn links to local images into figures, mark tables sortable."""

    def __init__(self, md: markdown.Markdown, base: Path, missing: list[str]) -> None:
        super().__init__(md)
        self.base = base
        self.missing = missing

    def _embed(self, img: ET.Element, ref: str) -> None:
        if _is_url(ref):
            return  # a remote image: the page's CSP blocks it, nothing is fetched
        p = _local(self.base, ref)
        if p is not None and p.is_file():
            img.set("src", _data_uri(p))
            return
        why = "missing" if p is not None else "outside the report's directory, not read"
        self.missing.append(ref)
        img.tag = "span"
        img.attrib = {"class": "missing"}
        img.text = f"(figure file {why}: {ref})"

    def run(self, root: ET.Element) -> None:
        parents = {child: parent for parent in root.iter() for child in parent}
        for img in list(root.iter("img")):
            self._embed(img, img.get("src", ""))
        for a in list(root.iter("a")):
            ref = a.get("href", "")
            if not ref.lower().endswith(IMAGE_SUFFIXES) or _is_url(ref):
                continue
            fig = ET.Element("figure")
            img = ET.SubElement(fig, "img", {"src": ref, "alt": "".join(a.itertext())})
            cap = ET.SubElement(fig, "figcaption")
            cap.text = "".join(a.itertext())
            self._embed(img, ref)
            parent = parents[a]
            parent[list(parent).index(a)] = fig
        for table in root.iter("table"):
            table.set("class", "sortable")


class _EmbedExtension(Extension):
    def __init__(self, base: Path, missing: list[str]) -> None:
        super().__init__()
        self.base = base
        self.missing = missing

    def extendMarkdown(self, md: markdown.Markdown) -> None:  # noqa: N802 (the library's name)
        md.treeprocessors.register(_Embed(md, self.base, self.missing), "arftc_embed", 0)


def render_html(
    text: str,
    *,
    base: str | Path,
    title: str | None = None,
    figures: Sequence[str | Path] = (),
    source: str | None = None,
) -> str:
    """One self-contained HTML page from a report's Markdown.

    Parameters
    ----------
    text : str
        The Markdown (GitHub-style tables, fenced code).
    base : str or Path
        Directory that relative figure paths in ``text`` are resolved against; files
        outside it are never read.
    title : str, optional
        Page title; default the first level-1 heading, else ``"arftc report"``.
    figures : sequence of path
        Further figures (relative to ``base`` or absolute under it) appended in a "Figures"
        section, e.g. a tuning study's ``history.png``; missing ones are skipped.
    source : str, optional
        Name of the Markdown file, quoted in the footer.

    Returns
    -------
    str
        The HTML document.
    """
    base = Path(base)
    extra = [Path(f) for f in figures]
    extra = [f if f.is_absolute() else base / f for f in extra]
    extra = [f for f in extra if f.is_file()]
    if extra:
        lines = ["", "## Figures", ""]
        for f in extra:
            rel = f.resolve().relative_to(base.resolve()).as_posix()
            lines += [f"![{f.name}]({rel})", "", f"*{f.name}*", ""]
        text = text.rstrip("\n") + "\n" + "\n".join(lines)
    missing: list[str] = []
    md = markdown.Markdown(
        extensions=["tables", "fenced_code", "sane_lists", "toc", _EmbedExtension(base, missing)],
        output_format="html",
    )
    body = md.convert(text)
    if title is None:
        heads = [t for t in md.toc_tokens if t.get("level") == 1]
        title = html.unescape(heads[0]["name"]) if heads else "arftc report"
    foot = f"generated by arftc {__version__}" + (f" from {source}" if source else "")
    if missing:
        foot += f"; {len(missing)} figure file(s) missing"
    return (
        "<!DOCTYPE html>\n<html lang='en'>\n<head>\n<meta charset='utf-8'>\n"
        f"<meta http-equiv='Content-Security-Policy' content=\"{_CSP}\">\n"
        "<meta name='viewport' content='width=device-width, initial-scale=1'>\n"
        "<link rel='icon' href='data:,'>\n"
        f"<title>{html.escape(title)}</title>\n<style>{_CSS}</style>\n</head>\n<body>\n"
        f"<main>\n{body}\n</main>\n<footer>{html.escape(foot)}</footer>\n"
        f"<script>{_JS}</script>\n</body>\n</html>\n"
    )


def write_html_report(
    markdown_path: str | Path,
    out: str | Path | None = None,
    *,
    figures: Sequence[str | Path] = (),
    title: str | None = None,
) -> Path:
    """Render ``markdown_path`` into ``report.html`` beside it (atomically); returns its path.

    Parameters
    ----------
    markdown_path : str or Path
        The report's Markdown (``report.md``, ``summary.md``); its directory is the base of
        its figure paths.
    out : str or Path, optional
        The HTML file; default ``report.html`` in the Markdown's directory.
    figures : sequence of path
        Further figures to embed (see :func:`render_html`).
    title : str, optional
        Page title (default the first level-1 heading).

    Returns
    -------
    Path
    """
    md_path = Path(markdown_path)
    target = Path(out) if out is not None else md_path.with_name("report.html")
    page = render_html(
        md_path.read_text(encoding="utf-8"),
        base=md_path.parent,
        title=title,
        figures=figures,
        source=md_path.name,
    )
    return write_text_atomic(target, page)
