"""Documents as a list of blocks, rendered to Markdown and to one self-contained HTML page.

Blocks: ``("h", level, text)``, ``("p", text)``, ``("table", header, rows)``,
``("img", path, alt)``, ``("pre", text)``; text may use ``**bold**`` and ```code```.
The budget (:mod:`orchestrator.budget_doc`) and the report (:mod:`orchestrator.report`)
are written this way.
"""

from __future__ import annotations

import base64
import html
import math
import re
from pathlib import Path

__all__ = ["render_markdown", "render_html", "fmt_m"]


def fmt_m(x) -> str:
    """A distance for a table: km from 1 km, whole metres from 10 m, else a decimal; "—" if missing."""
    if x is None or not isinstance(x, (int, float)) or not math.isfinite(x):
        return "—"
    return f"{x / 1000:.2f} km" if abs(x) >= 1000 else f"{x:.0f} m" if abs(x) >= 10 else f"{x:.1f} m"


def render_markdown(blocks: list, base: Path | None = None) -> str:
    """Markdown; images are links relative to ``base`` (the directory the file is written to)."""
    out = []
    for b in blocks:
        if b[0] == "h":
            out.append("#" * b[1] + " " + b[2])
        elif b[0] == "p":
            out.append(b[1])
        elif b[0] == "table":
            out.append("| " + " | ".join(b[1]) + " |")
            out.append("|" + "---|" * len(b[1]))
            out.extend("| " + " | ".join(str(c) for c in row) + " |" for row in b[2])
        elif b[0] == "img":
            path = Path(b[1])
            if base is not None:
                try:
                    path = path.resolve().relative_to(Path(base).resolve())
                except ValueError:
                    pass
            out.append(f"![{b[2]}]({path.as_posix()})")
        elif b[0] == "pre":
            out.append("```\n" + b[1].rstrip("\n") + "\n```")
        else:
            raise ValueError(f"unknown block {b[0]!r}")
        out.append("")
    return "\n".join(out)


def _inline_html(text: str) -> str:
    t = html.escape(str(text), quote=False)
    t = re.sub(r"`([^`]+)`", r"<code>\1</code>", t)
    return re.sub(r"\*\*([^*]+)\*\*", r"<b>\1</b>", t)


_CSS = ("body{font-family:sans-serif;max-width:70em;margin:2em auto;padding:0 1em;line-height:1.45;color:#222}"
        "table{border-collapse:collapse;margin:0.6em 0}td,th{border:1px solid #bbb;padding:0.2em 0.5em;"
        "text-align:left;font-size:0.92em}th{background:#eee}code,pre{background:#f4f4f4}pre{padding:0.6em;"
        "overflow-x:auto}img{max-width:100%;border:1px solid #ddd}")


def render_html(blocks: list, title: str) -> str:
    """One self-contained HTML page: every image embedded as a base64 PNG."""
    out = ["<!DOCTYPE html>", "<html lang=\"en\"><head><meta charset=\"utf-8\">",
           f"<title>{html.escape(title)}</title><style>{_CSS}</style></head><body>"]
    for b in blocks:
        if b[0] == "h":
            out.append(f"<h{b[1]}>{_inline_html(b[2])}</h{b[1]}>")
        elif b[0] == "p":
            out.append(f"<p>{_inline_html(b[1])}</p>")
        elif b[0] == "table":
            out.append("<table><tr>" + "".join(f"<th>{_inline_html(c)}</th>" for c in b[1]) + "</tr>")
            out.extend("<tr>" + "".join(f"<td>{_inline_html(c)}</td>" for c in row) + "</tr>" for row in b[2])
            out.append("</table>")
        elif b[0] == "img":
            data = base64.b64encode(Path(b[1]).read_bytes()).decode("ascii")
            out.append(f"<p><img alt=\"{html.escape(b[2])}\" src=\"data:image/png;base64,{data}\"></p>")
        elif b[0] == "pre":
            out.append(f"<pre>{html.escape(b[1])}</pre>")
        else:
            raise ValueError(f"unknown block {b[0]!r}")
    out.append("</body></html>")
    return "\n".join(out) + "\n"
