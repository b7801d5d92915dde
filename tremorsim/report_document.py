"""A report as a list of blocks, written as Markdown and as one self-contained HTML page
with the same content (the figures embedded as base64 PNG), so that the page can be mailed
or archived alone and the Markdown read beside its PNG files."""
from __future__ import annotations

import base64
import html
import re
from dataclasses import dataclass, field
from pathlib import Path


@dataclass(frozen=True)
class Heading:
    text: str
    level: int = 2


@dataclass(frozen=True)
class Paragraph:
    text: str   # inline Markdown: **bold**, `code`


@dataclass(frozen=True)
class Bullets:
    items: tuple[str, ...]


@dataclass(frozen=True)
class Table:
    header: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    caption: str = ""


@dataclass(frozen=True)
class Figure:
    path: Path          # a PNG beside the report
    caption: str
    anchor: str         # the HTML element id, fig-<anchor>


@dataclass
class Document:
    title: str
    blocks: list = field(default_factory=list)

    def add(self, *blocks) -> None:
        self.blocks.extend(blocks)


def _md_cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def to_markdown(doc: Document) -> str:
    """The Markdown text; figures are linked by their file names (beside the report)."""
    out = [f"# {doc.title}", ""]
    for block in doc.blocks:
        if isinstance(block, Heading):
            out += ["#" * block.level + " " + block.text, ""]
        elif isinstance(block, Paragraph):
            out += [block.text, ""]
        elif isinstance(block, Bullets):
            out += [f"- {item}" for item in block.items] + [""]
        elif isinstance(block, Table):
            if block.caption:
                out += [f"**{block.caption}**", ""]
            out.append("| " + " | ".join(_md_cell(h) for h in block.header) + " |")
            out.append("|" + "---|" * len(block.header))
            out += ["| " + " | ".join(_md_cell(c) for c in row) + " |" for row in block.rows]
            out.append("")
        elif isinstance(block, Figure):
            out += [f"![{block.caption}]({block.path.name})", "", f"*{block.caption}*", ""]
    return "\n".join(out)


def _inline(text: str) -> str:
    """Inline Markdown (``**bold**``, `` `code` ``) as HTML, everything else escaped."""
    escaped = html.escape(text, quote=False)
    escaped = re.sub(r"`([^`]+)`", r"<code>\1</code>", escaped)
    return re.sub(r"\*\*([^*]+)\*\*", r"<strong>\1</strong>", escaped)


STYLE = """
body { font-family: system-ui, -apple-system, 'Segoe UI', sans-serif; max-width: 1180px; margin: 2em auto;
       padding: 0 1.2em; color: #1d2330; line-height: 1.45; }
h1 { font-size: 1.7em; border-bottom: 2px solid #3b6ea5; padding-bottom: .2em; }
h2 { font-size: 1.3em; margin-top: 1.8em; color: #27496d; }
h3 { font-size: 1.1em; margin-top: 1.4em; }
table { border-collapse: collapse; margin: .6em 0 1.2em; font-size: .86em; }
th, td { border: 1px solid #c9d2de; padding: .25em .55em; text-align: left; vertical-align: top; }
th { background: #eef3f9; }
tr:nth-child(even) td { background: #f8fafc; }
p.caption { font-weight: 600; margin: 1em 0 .2em; }
code { background: #f1f3f6; padding: 0 .25em; border-radius: 3px; font-size: .92em; }
figure { margin: 1.2em 0; }
figure img { max-width: 100%; border: 1px solid #e1e6ee; }
figcaption { font-size: .9em; color: #4a5568; margin-top: .3em; }
"""


def to_html(doc: Document) -> str:
    """One self-contained page: inline CSS, figures as ``data:`` URIs, no script."""
    out = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
           '<meta name="viewport" content="width=device-width, initial-scale=1">',
           f"<title>{html.escape(doc.title)}</title><style>{STYLE}</style></head><body>",
           f"<h1>{html.escape(doc.title)}</h1>"]
    for block in doc.blocks:
        if isinstance(block, Heading):
            out.append(f"<h{block.level}>{_inline(block.text)}</h{block.level}>")
        elif isinstance(block, Paragraph):
            out.append(f"<p>{_inline(block.text)}</p>")
        elif isinstance(block, Bullets):
            out.append("<ul>" + "".join(f"<li>{_inline(i)}</li>" for i in block.items) + "</ul>")
        elif isinstance(block, Table):
            caption = f'<p class="caption">{_inline(block.caption)}</p>' if block.caption else ""
            head = "".join(f"<th>{_inline(h)}</th>" for h in block.header)
            body = "".join("<tr>" + "".join(f"<td>{_inline(str(c))}</td>" for c in row) + "</tr>"
                           for row in block.rows)
            out.append(f"{caption}<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>")
        elif isinstance(block, Figure):
            data = base64.b64encode(block.path.read_bytes()).decode("ascii")
            out.append(f'<figure id="fig-{block.anchor}"><img alt="{html.escape(block.caption)}" '
                       f'src="data:image/png;base64,{data}"><figcaption>{_inline(block.caption)}</figcaption></figure>')
    out.append("</body></html>")
    return "\n".join(out)


def write_document(doc: Document, out_dir: Path, stem: str = "report") -> tuple[Path, Path]:
    """``out_dir/<stem>.md`` and ``out_dir/<stem>.html``."""
    md, page = Path(out_dir) / f"{stem}.md", Path(out_dir) / f"{stem}.html"
    md.write_text(to_markdown(doc))
    page.write_text(to_html(doc))
    return md, page


__all__ = ["Bullets", "Document", "Figure", "Heading", "Paragraph", "Table", "to_html", "to_markdown",
           "write_document"]
