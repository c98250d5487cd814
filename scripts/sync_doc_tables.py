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
A sum over every matching row, for a number pooled over seeds, is written '#sum:<column>' (a
column of True/False counts the True):
    32<!-- = results/cpu/tables/demos_seeds.csv?case=person_hidden256&model=cvae_lstm#sum:successes -->
and '#sum:<column>/<kind>' sums one kind's count from cells written 'kind N; kind M' (a failures
column), an underscore in the kind standing for a space (and %XX for another character, %28 %29
for parentheses):
    62<!-- = results/cpu/tables/demos_seeds.csv?case=person_hidden256&model=cvae_lstm#sum:failures/block_missed -->
'#item:<column>/<i>' reads the i-th number (from 0) of a cell of space-separated numbers (a
per-seed 'values' cell):
    94.2<!-- = results/cpu/tables/results_seeds.csv?task=wiping&model=act&metric=tsr#item:values/2 -->
A query value may spell a space or another character as %XX (%20).
A figure kept from an earlier regeneration quotes the file as that commit holds it, 'path@commit':
    42<!-- = results/cpu/tables/starts.csv@335b040?task=wiping&model=act&kind=starts#successes -->
(the sync and the test read it with git show; a shallow clone without the commit skips it).
A number that is not measured (a criterion, a setting, a rule's threshold) names the constant of
the code that holds it, and the sync and the test fail where the constant's value differs:
    20<!-- fixed: common/evaluate/metrics.py:SEEDS_WITHIN_PTS --> points
The value is a literal (a number, or a dict, list or tuple of them) or arithmetic on the file's
earlier constants, or, in an experiment's TOML file, every value of a key:
    92<!-- fixed: experiments/ablation_latent.toml:steps --> steps
One of its numbers must equal the number (a number with decimals may round it to them), or equal
it as a percentage (0.9 for 90), in mm or ms (0.002 for 2), as a frequency (0.04 s for 25 Hz) or
in degrees (an angle in radians).
An index picks one row of a table of rows (`JOINTS[3]`), and a factor after the name scales it:
    320<!-- fixed: 03_train.py:CPU_STEPS/10 --> steps
A figure measured once and not regenerated (a benchmark's, a one-off study's) names the script
that measured it or the file it was computed from, which must exist:
    1.2<!-- once: scripts/bench/bench_models.py --> ms
The docs are README.md and every docs/*.md.
reproduce_all.sh runs this after 05_tables.py for the default cpu run directory.
`--problems DOC ...` writes nothing and lists what the tests would fail on in those docs' numbers
(doc_problems): numbers typed without a pointer, broken or stale pointers, wrong fixed numbers.
Usage: .venv/bin/python scripts/sync_doc_tables.py [--check | --problems README.md docs/*.md]
"""

from __future__ import annotations

import functools
import io
import math
import re
import sys
from pathlib import Path
from urllib.parse import unquote

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from common.io import git_show  # noqa: E402
BLOCK = re.compile(r"(<!-- table: (?P<path>[^ ]+) -->\n)(?P<body>.*?)(<!-- end table -->)", re.S)
CELL = r"<!-- = (?P<path>[^?#\s]+)\?(?P<query>[^#\s]*)#(?P<col>(?:sum:|item:)?\w+(?:/[\w%]+)?) -->"
QUOTE = re.compile(r"(?P<num>[-+−]?\d+(?:\.\d+)?)(?P<pct>%?)" + CELL)
TEXT = re.compile(r"(?P<stars>\*\*?)(?P<text>[^*\n]+)(?P=stars)" + CELL)
FIXED = re.compile(r"(?P<num>[-+−]?\d+(?:\.\d+)?)<!-- fixed: (?P<path>[^:\s]+):(?P<name>\w+(?:\[\d+\])*)"
                   r"(?P<op>[*/]\d+(?:\.\d+)?)? -->")
# A number in the docs' prose that a result or a setting gives: a percentage, "N of M", "N/M",
# "N points", "N mm", "N nats", and the settings' units "N ms", "N Hz", "N steps" and "N epochs".
# Each one carries a pointer: the cell it quotes (a QUOTE, or a file as an earlier commit holds it);
# for a number that is not measured (a criterion, a setting, a budget, a rule's threshold), the
# constant of the code or the experiment file that holds it (FIXED); or, for a figure measured
# once (a benchmark's), what measured it (ONCE). So no number of these kinds is typed by hand.
# Not read: seconds, minutes and hours (run times, from timings.txt and the measured-figures
# table, which no table of the pipeline holds), and rad and N m (the robot's and the one-off
# finger-friction study's figures). Code, the synced table blocks, text quoted whole (the claims
# table's cells) and the claim a table row states (its first two cells: the number and the
# paper's words) are not measured here.
MEASURED = re.compile(r"(?<![\w.\-])(?<!bootstrap )(?<!Wilson )(\d+(?:\.\d+)?)"
                      r"(?:%(?! (?:interval|bootstrap|Wilson))| of \d| points|/\d"
                      r"| mm\b| nats\b| ms\b| Hz\b| steps?\b| epochs?\b)")
POINTER = re.compile(r"<!-- (?:= |fixed: |once: ).*?-->", re.S)
# A figure measured once, by a benchmark or a one-off study, and not regenerated by the pipeline
# names what measured it (a script, or the file it was read from); the file must exist.
ONCE = re.compile(r"(?P<num>[-+−]?\d+(?:\.\d+)?)<!-- once: (?P<path>[^\s]+) -->")


@functools.lru_cache(maxsize=None)
def read_text(path: str) -> str:
    """A results file's text; 'path@commit' reads the file as that commit committed it (a figure
    the docs keep from an earlier regeneration), from the clone's history."""
    if "@" not in path:
        return (ROOT / path).read_text()
    path, commit = path.split("@", 1)
    text = git_show(commit, path)
    if text is None:
        raise FileNotFoundError(f"{path} as commit {commit} holds it: not in this clone's history")
    return text


@functools.lru_cache(maxsize=None)
def committed(path: str) -> bool:
    """Whether a quoted file can be read: a 'path@commit' needs that commit in the clone's history."""
    try:
        read_text(path)  # cached: the quote that follows reads the same text
    except FileNotFoundError:
        return False
    return True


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
                         for r in json.loads(read_text(path))])


@functools.lru_cache(maxsize=None)
def _frame(path: str):
    """A quoted file as a frame of text cells, parsed once (the frames filtered from it are new ones)."""
    import pandas as pd
    return (_records(path) if path.endswith(".json")
            else pd.read_csv(io.StringIO(read_text(path)), dtype=str, keep_default_na=False))


def matching_rows(path: str, query: str):
    """The rows of a CSV (or claims.json) whose columns equal every key=value of the query, as text;
    ValueError when the file lacks a key's column."""
    import pandas as pd
    frame = _frame(path)
    for key, want in (kv.split("=", 1) for kv in query.split("&") if kv):
        want = unquote(want)
        if key not in frame.columns:
            raise ValueError(f"{path} has no column {key!r}")
        col_vals = frame[key]
        try:
            frame = frame[pd.to_numeric(col_vals, errors="coerce") == float(want)]
        except ValueError:
            frame = frame[col_vals == want]
    return frame


def _column(path: str, query: str, col: str):
    """The column `col` of the rows matching the query; ValueError when no row matches."""
    frame = matching_rows(path, query)
    if not len(frame) or col not in frame.columns:
        raise ValueError(f"no row of {path} matches {query!r} with a column {col!r}")
    return frame[col]


def quoted_cell(path: str, query: str, col: str) -> str:
    """The text of the cell a doc quotes (QUOTE, TEXT); ValueError when no row matches, or more
    than one does (a query that a table's new rows make ambiguous must not quote the first)."""
    if col.startswith("sum:"):
        return repr(quoted_value(path, query, col))
    cells = _column(path, query, col)
    if len(cells) > 1:
        raise ValueError(f"{len(cells)} rows of {path} match {query!r}: a quoted cell needs a query "
                         f"that names one row (or a sum: column)")
    return str(cells.iloc[0])


def tally(cell: str, kind: str) -> int:
    """The count of one kind in a cell written 'kind N; kind M' (0 where the kind is absent)."""
    counts = {}
    for part in filter(None, (p.strip() for p in cell.split(";"))):
        name, _, n = part.rpartition(" ")
        if not name or not n.isdigit():
            raise ValueError(f"{part!r} is not 'kind N'")
        counts[name] = counts.get(name, 0) + int(n)
    return counts.get(kind, 0)


def quoted_value(path: str, query: str, col: str) -> float:
    """The number a prose number quotes (QUOTE): the first matching row's cell, or with 'sum:' the
    sum over every matching row; ValueError when no row matches."""
    if col.startswith("item:"):
        col, _, index = col[len("item:"):].partition("/")
        return float(quoted_cell(path, query, col).split()[int(index)])
    if not col.startswith("sum:"):
        return float(quoted_cell(path, query, col))
    col, _, kind = col[len("sum:"):].partition("/")
    cells = _column(path, query, col)
    if kind:
        kind = unquote(kind.replace("_", " "))
        return float(sum(tally(c, kind) for c in cells))
    return float(sum(1.0 if c == "True" else 0.0 if c == "False" else float(c) for c in cells))


def _flat(value) -> list[float]:
    """The numbers a literal holds: a number, or a dict, list or tuple of them, nested."""
    flat, todo = [], [value]
    while todo:
        v = todo.pop()
        if isinstance(v, dict):
            todo.extend(v.values())
        elif isinstance(v, (list, tuple, set)):
            todo.extend(v)
        elif isinstance(v, (int, float)) and not isinstance(v, bool):
            flat.append(float(v))
    return flat


def _toml_values(data, name: str) -> list:
    """Every value a key `name` has anywhere in a parsed TOML document (each [[case]] its own)."""
    out, todo = [], [data]
    while todo:
        v = todo.pop()
        if isinstance(v, dict):
            out.extend(x for k, x in v.items() if k == name)
            todo.extend(v.values())
        elif isinstance(v, list):
            todo.extend(v)
    return out


@functools.lru_cache(maxsize=None)
def fixed_values(path: str, name: str) -> list[float]:
    """The numbers a constant holds: a module-level constant of a Python file (a literal: a number,
    or a dict, list or tuple of them, or arithmetic on the file's earlier constants), or every value
    of a key of a TOML file (an experiment's setting); ValueError when there is no such constant."""
    import ast
    import operator
    name, *index = name.replace("]", "").split("[")  # JOINTS[3]: one row of a table of rows
    if path.endswith(".toml"):
        import tomllib
        found = _toml_values(tomllib.loads((ROOT / path).read_text()), name)
        if not found:
            raise ValueError(f"{path} has no key {name}")
        return _flat(found)
    ops = {ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul, ast.Div: operator.truediv}
    env: dict[str, object] = {}

    def value(node):  # a literal, a name bound above, np.pi, + - * / of them, tuples of them
        if isinstance(node, ast.Name) and node.id in env:
            return env[node.id]
        if isinstance(node, ast.Attribute) and ast.unparse(node) in ("np.pi", "math.pi"):
            return math.pi
        if isinstance(node, ast.BinOp) and type(node.op) in ops:
            return ops[type(node.op)](value(node.left), value(node.right))
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
            return -value(node.operand)
        if isinstance(node, (ast.Tuple, ast.List)):
            return tuple(value(e) for e in node.elts)
        return ast.literal_eval(node)

    for node in ast.parse((ROOT / path).read_text()).body:
        targets = (node.targets if isinstance(node, ast.Assign)
                   else [node.target] if isinstance(node, ast.AnnAssign) and node.value else [])
        for t in targets:
            elts = t.elts if isinstance(t, ast.Tuple) else [t]
            unpacked = isinstance(node.value, (ast.Tuple, ast.List)) and len(node.value.elts) == len(elts)
            for j, e in enumerate(elts):
                if not isinstance(e, ast.Name):
                    continue
                source = node.value if not isinstance(t, ast.Tuple) else node.value.elts[j] if unpacked else None
                try:
                    if source is None:
                        raise ValueError
                    env[e.id] = value(source)
                except (ValueError, TypeError, SyntaxError, ZeroDivisionError):
                    if e.id == name:
                        raise ValueError(f"{path}:{name} is not a literal") from None
                    continue
                if e.id == name:
                    found = env[e.id]
                    for i in index:
                        if not isinstance(found, (tuple, list)) or int(i) >= len(found):
                            raise ValueError(f"{path}:{name} has no item [{i}]")
                        found = found[int(i)]
                    return _flat(found)
    raise ValueError(f"{path} assigns no constant {name}")


def fixed_ok(num: str, path: str, name: str, op: str | None = None) -> bool:
    """A fixed number (FIXED) equals its constant (times or divided by `op`, e.g. '/10'), the
    constant as a percentage, a constant in metres or seconds written in millimetres or
    milliseconds, a period in seconds written as its frequency in Hz, or an angle in radians written
    in degrees; a number with decimals may round it to them (4.817 for 4.81710873)."""
    x = float(num.replace("−", "-"))
    decimals = len(num.split(".")[1]) if "." in num else 0
    k = float(op[1:]) if op else 1.0
    values = [v * k if op and op[0] == "*" else v / k for v in fixed_values(path, name)]
    # (the value as written, its tolerance): the constant itself exactly, a conversion to 1e-6
    shown = [(w, 1e-9 if w is v else 1e-6) for v in values
             for w in (v, 100 * v, 1000 * v, 1 / v if v else None, math.degrees(v)) if w is not None]
    return any(abs(x - w) < tol or (decimals and abs(x - round(w, decimals)) < 1e-9) for w, tol in shown)


def stale_fixed(text: str) -> list[str]:
    """The fixed numbers of a doc that differ from their constants."""
    return [m.group(0) for m in FIXED.finditer(text)
            if not fixed_ok(m.group("num"), m.group("path"), m.group("name"), m.group("op"))]


def format_like(quoted: str, value: float) -> str:
    decimals = len(quoted.split(".")[1]) if "." in quoted else 0
    text = f"{value:.{decimals}f}"
    return text if not quoted.startswith("+") or value < 0 else "+" + text


def unpointed_numbers(text: str) -> list[str]:
    """The measured numbers (MEASURED) of a doc's prose that carry no pointer, each with the 30
    characters before it."""
    text = TEXT.sub("<!-- = -->", BLOCK.sub("", text))  # a whole pointer: the next step reads it
    text = re.sub(r"^\|[^|\n]*\|[^|\n]*\|", "|", text, flags=re.M)
    text = re.sub(r"```.*?```|`[^`]*`|<!--.*?-->", lambda m: "<!--" if POINTER.fullmatch(m.group(0)) else "",
                  text, flags=re.S)
    return [text[max(0, m.start() - 30):m.end()].replace("\n", " ") for m in MEASURED.finditer(text)
            if not text.startswith("<!--", m.end(1))]


def doc_problems(text: str) -> list[str]:
    """Everything tests/test_docs.py would fail on in one doc's numbers, as lines: numbers without a
    pointer, broken pointers, quoted numbers and texts that differ from their cells, once marks that
    name no file, and fixed numbers that differ from their constants."""
    out = [f"no pointer: ...{x}" for x in unpointed_numbers(text)]
    for pattern, read, field in ((QUOTE, quoted_value, "num"), (TEXT, quoted_cell, "text")):
        for m in pattern.finditer(text):
            if not committed(m.group("path")):
                continue
            try:
                cell = read(m.group("path"), m.group("query"), m.group("col"))
            except Exception as e:  # noqa: BLE001 - a broken pointer is reported, not raised
                out.append(f"broken pointer {m.group(0)}: {e}")
                continue
            cell = format_like(m.group("num"), cell) if field == "num" else cell
            if cell != m.group(field):
                out.append(f"stale: {m.group(0)} (the cell says {cell!r})")
    out += [f"once mark names no file of the repository: {m.group(0)}" for m in ONCE.finditer(text)
            if not (ROOT / m.group("path")).exists()]
    try:
        out += [f"fixed number differs from its constant: {x}" for x in stale_fixed(text)]
    except Exception as e:  # noqa: BLE001
        out.append(f"broken fixed mark: {e}")
    return out


def doc_files() -> list[Path]:
    return [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def synced(text: str) -> str:
    def fill(m: re.Match) -> str:
        body = (ROOT / m.group("path")).read_text().strip() + "\n"
        return m.group(1) + body + m.group(4)

    def quote(m: re.Match) -> str:
        if not committed(m.group("path")):
            return m.group(0)
        value = quoted_value(m.group("path"), m.group("query"), m.group("col"))
        return format_like(m.group("num"), value) + m.group(0)[len(m.group("num")):]

    def quote_text(m: re.Match) -> str:
        if not committed(m.group("path")):
            return m.group(0)
        cell, stars = quoted_cell(m.group("path"), m.group("query"), m.group("col")), m.group("stars")
        return stars + cell + m.group(0)[len(stars + m.group("text")):]
    return TEXT.sub(quote_text, QUOTE.sub(quote, BLOCK.sub(fill, text)))


def report(paths: list[str]) -> int:
    """--problems: each named doc's doc_problems, and 1 where any doc has one."""
    bad = 0
    for arg in paths:
        found = doc_problems(Path(arg).read_text())
        bad += len(found)
        print(f"{arg}: {len(found)} problem(s)", *found, sep="\n  ")
    return 1 if bad else 0


def main() -> int:
    if "--problems" in sys.argv:
        return report(sys.argv[sys.argv.index("--problems") + 1:])
    stale = []
    for doc in doc_files():
        text = doc.read_text()
        wrong = stale_fixed(text)
        if wrong:
            print(f"{doc.relative_to(ROOT)}: fixed numbers that differ from their constants: {wrong}")
            return 1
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
