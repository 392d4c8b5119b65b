"""A self-contained HTML report: pass/fail checks at the top, then sections of text, tables and figures.

Figures are embedded as base64 PNG, so `report.html` is one file that can be mailed or archived.
"""
from __future__ import annotations

import base64
import html
from dataclasses import dataclass
from pathlib import Path


@dataclass
class Check:
    """One pass/fail criterion: `value` compared with `limit` (value <= limit unless `at_least`)."""
    name: str
    value: float
    limit: float
    unit: str = ""
    at_least: bool = False

    @property
    def passed(self) -> bool:
        if self.value != self.value:  # NaN never passes
            return False
        return self.value >= self.limit if self.at_least else self.value <= self.limit

    def as_dict(self) -> dict:
        return {"name": self.name, "value": self.value, "limit": self.limit, "unit": self.unit,
                "comparison": ">=" if self.at_least else "<=", "passed": self.passed}


def _fmt(value) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return html.escape(str(value))


_STYLE = """
body{font-family:system-ui,sans-serif;max-width:980px;margin:2em auto;color:#222;line-height:1.4}
table{border-collapse:collapse;margin:0.6em 0 1.2em}td,th{border:1px solid #ccc;padding:3px 8px;text-align:right}
th{background:#f2f2f2}td:first-child,th:first-child{text-align:left}
.pass{color:#0a6b2d;font-weight:600}.fail{color:#b00020;font-weight:600}
figure{margin:1em 0}figcaption{font-size:0.9em;color:#555}img{max-width:100%}
"""


class Report:
    def __init__(self, title: str):
        self.title = title
        self.checks: list[Check] = []
        self._body: list[str] = []

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks)

    def check(self, name: str, value: float, limit: float, unit: str = "", at_least: bool = False) -> Check:
        c = Check(name, float(value), float(limit), unit, at_least)
        self.checks.append(c)
        return c

    def heading(self, text: str, level: int = 2) -> None:
        self._body.append(f"<h{level}>{html.escape(text)}</h{level}>")

    def paragraph(self, text: str) -> None:
        self._body.append(f"<p>{html.escape(text)}</p>")

    def preformatted(self, text: str) -> None:
        self._body.append(f"<pre>{html.escape(text)}</pre>")

    def table(self, header: list[str], rows: list[list]) -> None:
        head = "".join(f"<th>{html.escape(h)}</th>" for h in header)
        body = "".join("<tr>" + "".join(f"<td>{_fmt(c)}</td>" for c in row) + "</tr>" for row in rows)
        self._body.append(f"<table><tr>{head}</tr>{body}</table>")

    def figure(self, png: bytes, caption: str) -> None:
        data = base64.b64encode(png).decode("ascii")
        self._body.append(f'<figure><img alt="{html.escape(caption)}" src="data:image/png;base64,{data}">'
                          f"<figcaption>{html.escape(caption)}</figcaption></figure>")

    def _checks_html(self) -> str:
        verdict = '<span class="pass">PASS</span>' if self.passed else '<span class="fail">FAIL</span>'
        n_fail = sum(not c.passed for c in self.checks)
        rows = "".join(
            f"<tr><td>{html.escape(c.name)}</td><td>{_fmt(c.value)} {html.escape(c.unit)}</td>"
            f"<td>{'&ge;' if c.at_least else '&le;'} {_fmt(c.limit)} {html.escape(c.unit)}</td>"
            f"<td class=\"{'pass' if c.passed else 'fail'}\">{'pass' if c.passed else 'FAIL'}</td></tr>"
            for c in self.checks)
        return (f"<h2>Verdict: {verdict} ({len(self.checks) - n_fail} of {len(self.checks)} checks passed)</h2>"
                f"<table><tr><th>check</th><th>measured</th><th>tolerance</th><th>result</th></tr>{rows}</table>")

    def html(self) -> str:
        return (f"<!DOCTYPE html><html><head><meta charset=\"utf-8\"><title>{html.escape(self.title)}</title>"
                f"<style>{_STYLE}</style></head><body><h1>{html.escape(self.title)}</h1>"
                f"{self._checks_html()}{''.join(self._body)}</body></html>")

    def write(self, path: str | Path) -> Path:
        path = Path(path)
        path.write_text(self.html(), encoding="utf-8")
        return path
