"""The markup every page of the report shares: its style sheet, number cells, tables, embedded PNG images and the
page frame (used by :mod:`tscdl_bayes.report.html` and :mod:`tscdl_bayes.report.compare`)."""

from __future__ import annotations

import base64
import html
import io
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["CSS", "fmt", "png_uri", "png_file_uri", "html_table", "html_page"]

CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Helvetica,Arial,sans-serif;margin:0 auto;max-width:1100px;
padding:0 18px 40px;color:#1d1d1f;line-height:1.4}
h1{font-size:1.5em;margin:18px 0 4px}h2{font-size:1.2em;border-bottom:1px solid #ddd;padding-bottom:3px;margin-top:28px}
h3{font-size:1em;margin:16px 0 4px}
table{border-collapse:collapse;font-size:.85em;margin:6px 0}th,td{border:1px solid #ddd;padding:2px 7px;text-align:right}
th{background:#f4f4f6}td.l,th.l{text-align:left}
.warn{background:#fff4e5;border:1px solid #f0b35b;border-radius:4px;padding:6px 12px;margin:10px 0}
.ok{background:#eef8ee;border:1px solid #9cd39c;border-radius:4px;padding:6px 12px;margin:10px 0}
.muted{color:#666;font-size:.85em}img{max-width:100%}.thumb{width:72px;height:auto;image-rendering:pixelated}
details{margin:8px 0}summary{cursor:pointer;font-weight:600}nav a{margin-right:12px}
pre{font-size:.8em;background:#f7f7f9;padding:8px;overflow-x:auto}
"""


def fmt(v: Any, digits: int = 2) -> str:
    """A table cell: yes / no, an integer, ``digits`` decimals, or a dash for a missing value."""
    if v is None:
        return "–"
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    try:
        x = float(v)
    except (TypeError, ValueError):
        return html.escape(str(v))
    if math.isnan(x):
        return "–"
    return f"{x:.{digits}f}"


def png_uri(fig) -> str:
    """A matplotlib figure as a PNG data URI (the figure is closed)."""
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    return "data:image/png;base64," + base64.b64encode(buf.getvalue()).decode("ascii")


def png_file_uri(path: Path | None) -> str | None:
    """A PNG file as a data URI, or None when there is none."""
    if path is None or not Path(path).exists():
        return None
    return "data:image/png;base64," + base64.b64encode(Path(path).read_bytes()).decode("ascii")


def html_table(headers: list[str], rows: list[list[str]], left: int = 1, text_last: bool = False) -> str:
    """A table, its first ``left`` columns (and the last, with ``text_last``) aligned left as text."""
    n = len(headers)

    def is_left(i: int) -> bool:
        return i < left or (text_last and i == n - 1)

    head = "".join(f'<th class="l">{h}</th>' if is_left(i) else f"<th>{h}</th>" for i, h in enumerate(headers))
    body = "".join(
        "<tr>" + "".join(f'<td class="l">{c}</td>' if is_left(i) else f"<td>{c}</td>" for i, c in enumerate(r))
        + "</tr>" for r in rows
    )
    return f"<table><tr>{head}</tr>{body}</table>"


def html_page(title: str, body: list[str], data: dict) -> str:
    """The whole page: ``body`` and ``data`` embedded as JSON (``<script id="report-data">``)."""
    blob = json.dumps(data, default=str).replace("</", "<\\/")
    return (f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
            f"<style>{CSS}</style></head><body>" + "\n".join(body)
            + f"<script type='application/json' id='report-data'>{blob}</script></body></html>")
