"""One renderer for every generated table: Markdown (a caption, a pipe table, a footer) and
LaTeX (the paper's tabular layout), plus the cell formats the tables share.

05_tables.py (and common/evaluate/claims.py) build rows of cell strings and hand them here; nothing else
writes a `|---|` line or a `\\begin{tabular}`.
"""

from __future__ import annotations

import numpy as np

from common import paper


# ------------------------------------------------------------------------------------ cells
def tsr_text(k: int, n: int) -> str:
    return f"{100.0 * k / n:.1f}% [{k}/{n}]"


def mde_cell(v: float, status: str) -> tuple[str, bool]:
    """An MDE cell's text and whether it is bold (below paper.MDE_BOLD_BELOW)."""
    if status != "ok" or not np.isfinite(v):
        return (status if status in ("not run", "no ref") else "--"), False
    return f"{v:.2f}", v < paper.MDE_BOLD_BELOW


def style(text: str, bold: bool, fmt: str) -> str:
    if fmt == "tex":
        text = text.replace("%", "\\%").replace("β", "$\\beta$").replace("γ", "$\\gamma$")
        return f"\\textbf{{{text}}}" if bold else text
    return f"**{text}**" if bold else text


def interval_text(lo: float, hi: float, digits: int) -> str:
    """' [lo, hi]' of a 95% interval, '' when it has none; an unbounded end reads -inf / inf."""
    return "" if np.isnan(lo) or np.isnan(hi) else f" [{lo:.{digits}f}, {hi:.{digits}f}]"


def num(v, fmt: str = "{:.2f}") -> str:
    """A number in `fmt`, '--' when it is not a finite number."""
    return fmt.format(v) if isinstance(v, (int, float, np.floating)) and np.isfinite(v) else "--"


def defined_text(pct: float) -> str:
    """'d% defined' for a cell undefined in some bootstrap resamples, '' otherwise."""
    return f"{pct:.1f}% defined" if np.isfinite(pct) and pct < 100 else ""


def diff_text(d: float, pp: bool) -> str:
    """ours - paper: percentage points for TSRs, two decimals otherwise; '' when unknown."""
    if not np.isfinite(d):
        return ""
    return f"{d:+.1f} pp" if pp else f"{d:+.2f}"


# ----------------------------------------------------------------------------------- tables
def markdown_rows(head: list[str], rows: list[list[str]]) -> list[str]:
    """The lines of a pipe table."""
    return (["| " + " | ".join(head) + " |", "|" + "|".join("---" for _ in head) + "|"]
            + ["| " + " | ".join(r) + " |" for r in rows])


def markdown(caption: str, head: list[str], rows: list[list[str]], footer: str) -> str:
    """**caption**, the table, and the footer that says where the numbers come from."""
    return "\n".join([f"**{caption}**", ""] + markdown_rows(head, rows) + ["", footer, ""])


def latex(caption: str, columns: str, head: list[str], rows: list[list[str]], label: str,
          small: bool = False, group: int | None = None) -> str:
    """A table environment in the paper's layout: `columns` is the tabular spec, `head` the
    header lines (without the line breaks), a rule after every `group` rows (else one at the end)."""
    lines = ["\\begin{table}[htbp]", "  \\centering", f"  \\caption{{{caption} (ours vs. paper)}}"]
    lines += ["  \\small"] if small else []
    lines += [f"  \\begin{{tabular}}{{{columns}}}", "    \\hline"]
    lines += [f"    {h}" for h in head[:-1]] + [f"    {head[-1]} \\\\", "    \\hline\\hline"]
    for i, r in enumerate(rows):
        lines.append("    " + " & ".join(r) + " \\\\")
        if group and i % group == group - 1:
            lines.append("    \\hline")
    if not group:
        lines.append("    \\hline")
    lines += ["  \\end{tabular}", f"  \\label{{{label}}}", "\\end{table}", ""]
    return "\n".join(lines)
