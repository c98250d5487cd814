"""Copy the generated tables into the docs between their markers, so the docs show the committed
tables and cannot drift from them (tests/test_docs.py fails when they do).

A block in README.md or docs/*.md:
    <!-- table: results/cpu/tables/wiping_results.md -->
    ... (replaced by that file's content) ...
    <!-- end table -->
reproduce_all.sh runs this after 05_tables.py for the default cpu run directory.
Usage: .venv/bin/python scripts/sync_doc_tables.py [--check]
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BLOCK = re.compile(r"(<!-- table: (?P<path>[^ ]+) -->\n)(?P<body>.*?)(<!-- end table -->)", re.S)


def doc_files() -> list[Path]:
    return [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def synced(text: str) -> str:
    def fill(m: re.Match) -> str:
        body = (ROOT / m.group("path")).read_text().strip() + "\n"
        return m.group(1) + body + m.group(4)
    return BLOCK.sub(fill, text)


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
