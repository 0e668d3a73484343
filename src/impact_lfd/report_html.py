"""The report as one self-contained HTML file: a tiny Markdown-to-HTML for the report's own constructs.

:func:`to_html` understands exactly what :mod:`impact_lfd.report` writes: ``#``-headings, paragraphs,
``|``-tables, ``*`` bullet lists, an image alone in its paragraph (embedded as a base64 PNG; followed by
its ``*Figure ...*`` caption paragraph it becomes a ``<figure>``), links (a link to an ``.mp4`` also gets
a playable ``<video>`` with a path relative to the report), and inline ``**bold**``, ``*italic*`` and
```code```. Standard library only; everything is escaped with :func:`html.escape`.
"""

from __future__ import annotations

import base64
import html
import mimetypes
import re
from pathlib import Path

_IMG = re.compile(r"^!\[([^\]]*)\]\(([^)]+)\)$")
_LINK = re.compile(r"\[([^\]]+)\]\(([^)\s]+)\)")
_CODE = re.compile(r"`([^`]+)`")
_BOLD = re.compile(r"\*\*(.+?)\*\*")
_ITAL = re.compile(r"(?<![\w*])\*(?!\s)(.+?)(?<!\s)\*(?![\w*])")

CSS = """
body { font-family: system-ui, sans-serif; max-width: 1100px; margin: 2em auto; padding: 0 1em;
       line-height: 1.45; color: #222; }
table { border-collapse: collapse; margin: 0.8em 0; font-size: 0.9em; }
th, td { border: 1px solid #bbb; padding: 0.25em 0.5em; text-align: left; vertical-align: top; }
th { background: #eee; }
code { background: #f3f3f3; padding: 0 0.2em; }
figure { margin: 1.5em 0; } figure img { max-width: 100%; }
figcaption { font-size: 0.9em; color: #333; max-width: 900px; }
video { max-width: 100%; display: block; margin: 0.3em 0 1em; }
"""


def _inline(text: str, base: Path) -> str:
    """Escape ``text`` and turn the inline constructs into HTML (code spans first: they hold no markup)."""
    out, last = [], 0
    for m in _CODE.finditer(text):
        out.append(_inline_nocode(text[last:m.start()], base))
        out.append(f"<code>{html.escape(m.group(1))}</code>")
        last = m.end()
    out.append(_inline_nocode(text[last:], base))
    return "".join(out)


def _inline_nocode(text: str, base: Path) -> str:
    parts, last = [], 0
    for m in _LINK.finditer(text):
        parts.append(_emph(html.escape(text[last:m.start()], quote=False)))
        href = m.group(2)
        parts.append(f'<a href="{html.escape(href)}">{_emph(html.escape(m.group(1), quote=False))}</a>')
        last = m.end()
    parts.append(_emph(html.escape(text[last:], quote=False)))
    return "".join(parts)


def _emph(s: str) -> str:
    s = _BOLD.sub(r"<strong>\1</strong>", s)
    return _ITAL.sub(r"<em>\1</em>", s)


def _img(alt: str, src: str, base: Path) -> str:
    p = base / src
    if p.is_file():
        mime = mimetypes.guess_type(p.name)[0] or "image/png"
        data = base64.b64encode(p.read_bytes()).decode("ascii")
        return f'<img alt="{html.escape(alt)}" src="data:{mime};base64,{data}">'
    return f'<img alt="{html.escape(alt)} (missing: {html.escape(src)})" src="{html.escape(src)}">'


def _videos(text: str) -> str:
    return "".join(f'<video controls preload="metadata" src="{html.escape(h)}"></video>'
                   for h in (m.group(2) for m in _LINK.finditer(text)) if h.lower().endswith(".mp4"))


def _cells(line: str) -> list[str]:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def _blocks(md: str) -> list[list[str]]:
    """Blank-line separated blocks; a table or a list also ends a paragraph before it."""
    blocks: list[list[str]] = []
    cur: list[str] = []
    for ln in md.splitlines():
        if not ln.strip():
            if cur:
                blocks.append(cur)
            cur = []
            continue
        kind = "t" if ln.lstrip().startswith("|") else "l" if ln.startswith("* ") else "h" if ln.startswith(
            "#") else "p"
        prev = None if not cur else ("t" if cur[-1].lstrip().startswith("|") else "l" if cur[-1].startswith(
            "* ") else "p")
        if cur and (kind == "h" or (kind != prev and not (prev == "l" and kind == "p"))):
            blocks.append(cur)
            cur = []
        cur.append(ln)
        if kind == "h":
            blocks.append(cur)
            cur = []
    if cur:
        blocks.append(cur)
    return blocks


def to_html(md: str, base, title: str = "impact-lfd reproduction report") -> str:
    """The HTML page of the report Markdown ``md``; images are read from paths relative to ``base``."""
    base = Path(base)
    body: list[str] = []
    blocks = _blocks(md)
    k = 0
    while k < len(blocks):
        b = blocks[k]
        first = b[0]
        m = _IMG.match(first.strip()) if len(b) == 1 else None
        if first.startswith("#"):
            n = len(first) - len(first.lstrip("#"))
            body.append(f"<h{n}>{_inline(first[n:].strip(), base)}</h{n}>")
        elif m:
            cap = ""
            if k + 1 < len(blocks) and blocks[k + 1][0].startswith("*Figure"):
                k += 1
                cap = f"<figcaption>{_inline(' '.join(blocks[k]), base)}</figcaption>"
            body.append(f"<figure>{_img(m.group(1), m.group(2), base)}{cap}</figure>")
        elif first.lstrip().startswith("|"):
            head = _cells(first)
            rows = [_cells(r) for r in b[2:]] if len(b) > 1 and set(b[1].replace("|", "").strip()) <= set(
                "-: ") else [_cells(r) for r in b[1:]]
            t = ["<table><thead><tr>", *(f"<th>{_inline(c, base)}</th>" for c in head), "</tr></thead><tbody>"]
            for r in rows:
                t += ["<tr>", *(f"<td>{_inline(c, base)}</td>" for c in r), "</tr>"]
            t.append("</tbody></table>")
            body.append("".join(t))
        elif first.startswith("* "):
            items: list[str] = []
            for ln in b:
                if ln.startswith("* "):
                    items.append(ln[2:])
                else:
                    items[-1] += " " + ln.strip()
            body.append("<ul>" + "".join(f"<li>{_inline(i, base)}{_videos(i)}</li>" for i in items) + "</ul>")
        else:
            text = " ".join(ln.strip() for ln in b)
            body.append(f"<p>{_inline(text, base)}</p>")
        k += 1
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{html.escape(title)}</title><style>{CSS}</style></head>\n<body>\n"
            + "\n".join(body) + "\n</body></html>\n")
