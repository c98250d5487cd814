"""The docs show the committed tables, they do not copy them by hand: every table block in
README.md and docs/*.md equals the generated file it names (scripts/sync_doc_tables.py writes
them), and every file the docs link to under results/ exists."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
_spec = importlib.util.spec_from_file_location("sync_docs", ROOT / "scripts" / "sync_doc_tables.py")
sync = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(sync)


def test_doc_tables_equal_the_generated_tables():
    n = 0
    for doc in sync.doc_files():
        for m in sync.BLOCK.finditer(doc.read_text()):
            generated = (ROOT / m.group("path")).read_text().strip() + "\n"
            assert m.group("body") == generated, f"{doc.name}'s copy of {m.group('path')} is stale"
            n += 1
    assert n >= 5, "the docs embed (almost) no generated table"


def test_numbers_quoted_in_the_prose_equal_their_cells():
    n = 0
    for doc in sync.doc_files():
        for m in sync.QUOTE.finditer(doc.read_text()):
            value = sync.quoted_value(m.group("path"), m.group("query"), m.group("col"))
            assert m.group("num") == sync.format_like(m.group("num"), value), \
                f"{doc.name} quotes {m.group('num')} for {m.group('path')}?{m.group('query')}#{m.group('col')} = {value}"
            n += 1
    assert n >= 10, "the docs' prose quotes (almost) no checked number"


def test_a_stale_quoted_number_is_detected(tmp_path):
    csv = "results/cpu/tables/starts.csv"
    value = sync.quoted_value(csv, "task=wiping&model=act&kind=starts", "tsr")
    text = f"ACT succeeds in 1.0%<!-- = {csv}?task=wiping&model=act&kind=starts#tsr --> of its starts"
    assert sync.format_like("1.0", value) in sync.synced(text)
    if round(value, 1) != 1.0:
        assert sync.synced(text) != text


def test_a_stale_copy_is_detected():
    text = ("x\n<!-- table: results/cpu/tables/oracle.md -->\nold numbers\n<!-- end table -->\n")
    assert sync.synced(text) != text and "old numbers" not in sync.synced(text)


def test_linked_result_files_exist():
    for doc in sync.doc_files():
        for target in re.findall(r"\]\(((?:\.\./)?results/[^)#\s]+)\)", doc.read_text()):
            path = (doc.parent / target).resolve()
            assert path.exists(), f"{doc.name} links to {target}, which does not exist"


def test_files_the_code_names_exist():
    """Every docs/*.md and tests/test_*.py that a module, stage or test names in its text exists
    (the robot model once pointed to a design card and a robot test file that were not there)."""
    named = set()
    for path in [*ROOT.glob("*.py"), *ROOT.glob("common/**/*.py"), *ROOT.glob("scripts/**/*.py"), *ROOT.glob("tests/**/*.py")]:
        named |= {(m, path.name) for m in re.findall(r"\b((?:docs/[\w.-]+\.md)|(?:tests/(?:\w+/)?test_\w+\.py))", path.read_text())}
    assert named, "no reference found: the pattern is broken"
    missing = sorted(f"{ref} (in {src})" for ref, src in named if not (ROOT / ref).exists())
    assert not missing, missing
