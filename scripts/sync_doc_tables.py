"""Copy the generated tables into the docs between their markers, and the numbers the prose quotes
from them, so the docs show the committed results and cannot drift from them (tests/test_docs.py
fails when they do).

A block in README.md or docs/*.md:
    <!-- table: results/cpu/tables/wiping_results.md -->
    ... (replaced by that file's content) ...
    <!-- end table -->
A number in the prose, followed by the cell it quotes (invisible when rendered):
    0.07<!-- = results/cpu/tables/wiping_results.csv?model=cvae_lstm_proposed&axis=2&directive=temporal#set0 -->
The first row of the CSV whose columns equal every key=value (compared as text, or as numbers
where both parse) gives the column after '#'; the number is rewritten with as many decimals as it
has (a trailing % is kept). Where no row matches, the sync and the test fail.
A text cell (a verdict, a cell of values with intervals) is quoted between one or two asterisks,
so it reads in italics or bold:
    **inconclusive**<!-- = results/cpu/tables/seeds.csv?id=2#pooled_raw -->
and is rewritten as the cell's text. Besides a CSV, claims.json can be quoted the same way; its
dict fields are written as the claims table writes them, in the claim's order (the ours_* values
joined by '; ', the paper's numbers by common/evaluate/claims.py paper_text).
The docs are README.md and every docs/*.md.
reproduce_all.sh runs this after 05_tables.py for the default cpu run directory.
Usage: .venv/bin/python scripts/sync_doc_tables.py [--check]
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BLOCK = re.compile(r"(<!-- table: (?P<path>[^ ]+) -->\n)(?P<body>.*?)(<!-- end table -->)", re.S)
CELL = r"<!-- = (?P<path>[^?#\s]+)\?(?P<query>[^#\s]*)#(?P<col>\w+) -->"
QUOTE = re.compile(r"(?P<num>[-+−]?\d+(?:\.\d+)?)(?P<pct>%?)" + CELL)
TEXT = re.compile(r"(?P<stars>\*\*?)(?P<text>[^*\n]+)(?P=stars)" + CELL)


def _records(path: str):
    """A JSON list of claims (claims.json) as a frame of text cells, each dict field written as
    the claims table writes it, in the claim's order."""
    import json

    import pandas as pd
    sys.path.insert(0, str(ROOT))
    from common.evaluate.claims import claim_keys, paper_text

    def text(v, rec: dict) -> str:
        if not isinstance(v, dict):
            return "" if v is None else str(v)
        v = {k: v[k] for k in claim_keys(rec["id"])}
        return "; ".join(v.values()) if all(isinstance(x, str) for x in v.values()) else paper_text(v)
    return pd.DataFrame([{k: text(v, r) for k, v in r.items()}
                         for r in json.loads((ROOT / path).read_text())])


def quoted_cell(path: str, query: str, col: str) -> str:
    """The text of the cell a doc quotes (QUOTE, TEXT); ValueError when no row matches."""
    import pandas as pd
    frame = (_records(path) if path.endswith(".json")
             else pd.read_csv(ROOT / path, dtype=str, keep_default_na=False))
    for key, want in (kv.split("=", 1) for kv in query.split("&") if kv):
        if key not in frame.columns:
            raise ValueError(f"{path} has no column {key!r}")
        col_vals = frame[key]
        try:
            frame = frame[pd.to_numeric(col_vals, errors="coerce") == float(want)]
        except ValueError:
            frame = frame[col_vals == want]
    if not len(frame) or col not in frame.columns:
        raise ValueError(f"no row of {path} matches {query!r} with a column {col!r}")
    return str(frame.iloc[0][col])


def quoted_value(path: str, query: str, col: str) -> float:
    """The number a prose number quotes (QUOTE); ValueError when no row matches."""
    return float(quoted_cell(path, query, col))


def format_like(quoted: str, value: float) -> str:
    decimals = len(quoted.split(".")[1]) if "." in quoted else 0
    text = f"{value:.{decimals}f}"
    return text if not quoted.startswith("+") or value < 0 else "+" + text


def doc_files() -> list[Path]:
    return [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def synced(text: str) -> str:
    def fill(m: re.Match) -> str:
        body = (ROOT / m.group("path")).read_text().strip() + "\n"
        return m.group(1) + body + m.group(4)

    def quote(m: re.Match) -> str:
        value = quoted_value(m.group("path"), m.group("query"), m.group("col"))
        return format_like(m.group("num"), value) + m.group(0)[len(m.group("num")):]

    def quote_text(m: re.Match) -> str:
        cell, stars = quoted_cell(m.group("path"), m.group("query"), m.group("col")), m.group("stars")
        return stars + cell + m.group(0)[len(stars + m.group("text")):]
    return TEXT.sub(quote_text, QUOTE.sub(quote, BLOCK.sub(fill, text)))


def main() -> int:
    stale = []
    for doc in doc_files():
        text = doc.read_text()
        new = synced(text)
        if new == text:
            continue
        stale.append(doc.relative_to(ROOT))
        if "--check" not in sys.argv:
            doc.write_text(new)
    if "--check" in sys.argv and stale:
        print(f"tables differ from the generated ones in {', '.join(map(str, stale))}; "
              "run scripts/sync_doc_tables.py")
        return 1
    print(f"sync_doc_tables: {len(stale)} doc(s) updated")
    return 0


if __name__ == "__main__":
    sys.exit(main())
