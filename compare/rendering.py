"""How a report's and a study's numbers read: number formatting, Markdown tables and HTML pages.

Everything here formats what `compare.summary` (and a study) computed; nothing computes a figure or
reads a recording. The figures (PNG) are drawn by `compare.plots`.
"""

from __future__ import annotations

import base64
import html
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

#: The pages' style sheet: sans-serif text, compact tables with right-aligned numbers, names left-aligned.
PAGE_STYLE = ("body{font-family:sans-serif;margin:2em;max-width:1200px} table{border-collapse:collapse;font-size:13px}"
              " td,th{border:1px solid #ccc;padding:3px 6px;text-align:right} th{background:#f3f3f3}"
              " td:first-child,th:first-child{text-align:left}")


# ------------------------------------------------------------------ numbers
def format_value(value: Any) -> str:
    """A table cell: a float with two decimals (``"-"`` for NaN), anything else as `str` gives it."""
    if isinstance(value, (float, np.floating)):
        return "-" if math.isnan(value) else f"{value:.2f}"
    return str(value)


def format_factor(value: float | None) -> str:
    """A real-time factor with three significant digits (an observer's is about 1e-3: '0.00' would hide it)."""
    return "-" if value is None or math.isnan(value) else f"{value:.3g}"


def format_figure(value: float | None, unit: str) -> str:
    """A figure with two decimals and its unit: ``" ms"`` when ``unit`` is ``"ms"``, else ``" %"``; ``"-"`` for
    None or NaN."""
    return "-" if value is None or math.isnan(value) else f"{value:.2f}{' ms' if unit == 'ms' else ' %'}"


def format_rounded(value: float, unit: str = " %") -> str:
    """A figure in a sentence: one decimal and ``unit`` (``"n/a"`` for NaN)."""
    return "n/a" if math.isnan(value) else f"{value:.1f}{unit}"


# ------------------------------------------------------------------ Markdown
def escape_md(text: Any) -> str:
    """Text for a Markdown table or line: no HTML, no cell breaks (names may come from files and plugins)."""
    return html.escape(" ".join(str(text).split())).replace("|", "&#124;").replace("`", "&#96;")


def markdown_table(head: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    """A Markdown table: the ``head`` titles as they are, every cell formatted (`format_value`) and escaped."""
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(escape_md(format_value(cell)) for cell in row) + " |" for row in rows]
    return "\n".join(lines)


# ------------------------------------------------------------------ HTML
def markdown_table_html(text: str) -> str:
    """A Markdown table (head line, rule line, body lines) as an HTML table; ``**bold**`` cells stay bold."""
    lines = [line.strip().strip("|").split("|") for line in text.strip().splitlines()]
    head, body = lines[0], lines[2:]

    def cell(value: str, tag: str) -> str:
        value = value.strip()
        if value.startswith("**") and value.endswith("**"):
            return f"<{tag}><b>{html.escape(html.unescape(value[2:-2]))}</b></{tag}>"
        return f"<{tag}>{html.escape(html.unescape(value))}</{tag}>"

    rows = "".join("<tr>" + "".join(cell(c, "td") for c in line) + "</tr>" for line in body)
    return "<table><thead><tr>" + "".join(cell(c, "th") for c in head) + f"</tr></thead><tbody>{rows}</tbody></table>"


def page_head(title: str, *, style: str = PAGE_STYLE, separator: str = "") -> str:
    """An HTML page up to its open ``<body>``: the title (escaped) and the style sheet ``style``.

    ``separator`` goes between the doctype line, the title and the style (the run report puts each on
    its own line).
    """
    return separator.join(("<!doctype html><html><head><meta charset='utf-8'>", f"<title>{html.escape(title)}</title>",
                           f"<style>{style}</style></head><body>"))


def png_data_uri(png: bytes) -> str:
    """A PNG image as a ``data:`` URI, for a page that opens offline with its figures inlined."""
    return f"data:image/png;base64,{base64.b64encode(png).decode()}"
