"""One command-line idiom for the five stages: a config dataclass becomes an argparse parser.

Each field is a flag (`run_dir` -> `--run-dir`) whose help is the string literal under the field
(the dataclass's own docs, read with `ast`) and whose default is the field's; a field with
metadata={"cli": False} is not a flag. bool fields are switches; tuple fields named in `repeat`
take one value per use (`--task wiping --task pick_and_place`, the singular flag), other tuple
fields a list (`--extra-run-dirs A B`); `choices` limits a field's values (each value of a tuple).
Values are checked once, in the dataclass's `__post_init__` (common.io.check_choice), so a config
built in code is checked as strictly as one from the command line. A bad flag, value or number
ends the process with one line and exit status 2, as a StageError does (common.io.run_stage).

Choice: a small helper rather than `tyro` (which CleanRL uses, and which reads the same field
docstrings). Measured here: tyro 1.0.17 imports in 0.07 s and writes a clear --help, but it adds
three packages, renames our flags (`--tasks a b`), and its errors are multi-line boxes where
every stage here refuses bad input in one line.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import subprocess
import sys
import textwrap
import typing
from pathlib import Path

from common.io import StageError


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> typing.NoReturn:  # one line, exit 2
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        sys.exit(2)


def field_docs(cls) -> dict[str, str]:
    """Each dataclass field's docstring (the string literal right under it)."""
    tree = ast.parse(textwrap.dedent(inspect.getsource(cls)))
    body = tree.body[0].body
    return {a.target.id: " ".join(b.value.value.split()) for a, b in zip(body, body[1:])
            if isinstance(a, ast.AnnAssign) and isinstance(a.target, ast.Name)
            and isinstance(b, ast.Expr) and isinstance(b.value, ast.Constant)}


def _on_cli(f: dataclasses.Field) -> bool:
    """Fields left off the command line: init=False, or metadata={"cli": False}."""
    return f.init and f.metadata.get("cli", True)


def _flag(name: str, repeat: dict[str, str]) -> str:
    return "--" + repeat.get(name, name).replace("_", "-")


def _kind(tp) -> type:
    """The argparse type of a field annotation (str, int, float, Path, or a tuple's element)."""
    origin, args = typing.get_origin(tp), [a for a in typing.get_args(tp) if a is not type(None)]
    if tp is tuple:
        return str
    if origin is tuple:
        return _kind(args[0]) if args else str
    if args:  # X | None
        return _kind(args[0])
    return tp


def parser(cls, description: str, choices: dict | None = None,
           repeat: dict[str, str] | None = None) -> argparse.ArgumentParser:
    """The parser of config dataclass `cls`. repeat: tuple field -> its singular flag name."""
    choices, repeat = choices or {}, repeat or {}
    hints = typing.get_type_hints(cls)
    docs = field_docs(cls)
    p = _Parser(description=description, formatter_class=argparse.RawDescriptionHelpFormatter)
    for f in dataclasses.fields(cls):
        if not _on_cli(f):
            continue
        tp, flag, doc = hints[f.name], _flag(f.name, repeat), docs.get(f.name, "")
        default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        if tp is bool:
            p.add_argument(flag, dest=f.name, action="store_true", help=doc)
        elif f.name in repeat:
            shown = " ".join(map(str, default)) or "none"
            p.add_argument(flag, dest=f.name, action="append", type=_kind(tp),
                           choices=choices.get(f.name), help=f"{doc} (repeatable; default: {shown})")
        elif tp is tuple or typing.get_origin(tp) is tuple:
            p.add_argument(flag, dest=f.name, nargs="*", type=_kind(tp), default=default,
                           choices=choices.get(f.name), help=doc)
        else:
            shown = "" if default is None or "default" in doc else f" (default: {default})"
            p.add_argument(flag, dest=f.name, type=_kind(tp), default=default,
                           choices=choices.get(f.name), help=doc + shown)
    return p


def parse(cls, argv=None, description: str = "", choices: dict | None = None,
          repeat: dict[str, str] | None = None):
    """Parse argv into a `cls` (its __post_init__ validates); repeatable flags left out keep the
    field's default."""
    ns = vars(parser(cls, description, choices, repeat).parse_args(argv))
    for name in repeat or {}:
        if ns.get(name) is None:
            ns.pop(name)
    return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in ns.items()})


def to_argv(cfg, repeat: dict[str, str] | None = None) -> list[str]:
    """The flags that parse back into `cfg` (for child processes)."""
    repeat = repeat or {}
    argv = []
    for f in dataclasses.fields(cfg):
        if not _on_cli(f):
            continue
        value, flag = getattr(cfg, f.name), _flag(f.name, repeat)
        if isinstance(value, bool):
            argv += [flag] if value else []
        elif f.name in repeat:
            for v in value:
                argv += [flag, str(v)]
        elif isinstance(value, tuple):
            argv += [flag, *map(str, value)] if value else []
        elif value is not None:
            argv += [flag, str(value)]
    return argv


def as_path(value, default: Path) -> Path:
    """A run directory as a Path (`default` when unset)."""
    return Path(value) if value not in (None, "") else default


def run_per_task(script: Path, children: dict, what: str, repeat: dict[str, str] | None = None) -> None:
    """Run `script` once per task in parallel child processes, each with its own config
    ({task: cfg}), and wait; StageError naming the tasks whose child failed (each child prints
    its own messages). 03_train and 04_rollout use it to put one task on each core."""
    procs = {task: subprocess.Popen([sys.executable, str(Path(script).resolve())] + to_argv(cfg, repeat))
             for task, cfg in children.items()}
    failed = [task for task, p in procs.items() if p.wait()]
    if failed:
        raise StageError(f"{what} failed for task(s) {failed} (see messages above)")
