"""Check one doc's numbers as tests/test_docs.py does, without writing any file: the numbers typed
without a pointer, the quoted numbers and texts that differ from their cells, and the fixed numbers
that differ from their constants.
Usage: .venv/bin/python scripts/check_doc_numbers.py docs/WEIGHTS.md [...]"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from common.io import load_script  # noqa: E402

sync = load_script(ROOT / "scripts" / "sync_doc_tables.py", "sync_docs")
docs = load_script(ROOT / "tests" / "test_docs.py", "test_docs")


def problems(path: Path) -> list[str]:
    text, out = path.read_text(), []
    out += [f"no pointer: ...{x}" for x in docs.unpointed_numbers(text)]
    for m in sync.QUOTE.finditer(text):
        if not sync.committed(m.group("path")):
            continue
        try:
            value = sync.format_like(m.group("num"), sync.quoted_value(m.group("path"), m.group("query"), m.group("col")))
        except Exception as e:  # noqa: BLE001 - a broken pointer is reported, not raised
            out.append(f"broken pointer {m.group(0)}: {e}")
            continue
        if value != m.group("num"):
            out.append(f"stale: {m.group(0)} (the cell says {value})")
    for m in sync.TEXT.finditer(text):
        try:
            cell = sync.quoted_cell(m.group("path"), m.group("query"), m.group("col"))
        except Exception as e:  # noqa: BLE001
            out.append(f"broken pointer {m.group(0)}: {e}")
            continue
        if cell != m.group("text"):
            out.append(f"stale text: {m.group(0)} (the cell says {cell!r})")
    try:
        out += [f"fixed number differs from its constant: {x}" for x in sync.stale_fixed(text)]
    except Exception as e:  # noqa: BLE001
        out.append(f"broken fixed mark: {e}")
    return out


if __name__ == "__main__":
    bad = 0
    for arg in sys.argv[1:]:
        found = problems(Path(arg))
        bad += len(found)
        print(f"{arg}: {len(found)} problem(s)", *found, sep="\n  ")
    sys.exit(1 if bad else 0)
