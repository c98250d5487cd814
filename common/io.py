"""File I/O shared by the stages: atomic writes, run directories, one-line errors.

Every write goes to a temporary name in the same folder and is renamed into place, so a crash
never leaves half a file. Stages raise `StageError` for bad input; `run_stage` turns it into a
one-line message on stderr and exit status 2, with no traceback.
"""

from __future__ import annotations

import functools
import json
import os
import shutil
import subprocess
import sys
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np

PROFILES = ("smoke", "cpu", "paper")


class StageError(Exception):
    """Bad input or a broken artefact: reported as one line, never as a traceback."""


def run_stage(main: Callable[[], Any]) -> None:
    """Run a stage's main(); a StageError ends the process with a one-line error."""
    try:
        main()
    except StageError as err:
        print(f"error: {err}", file=sys.stderr)
        sys.exit(2)
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        sys.exit(130)


def check_choice(kind: str, value: str, allowed) -> None:
    """Raise a one-line StageError unless value is one of allowed (e.g. a task or model name)."""
    if value not in allowed:
        raise StageError(f"unknown {kind} {value!r} (choose from {', '.join(allowed)})")


def check_at_least(cfg, lowest: int, *names: str, note: str = "") -> None:
    """Raise a one-line StageError unless every numeric field `names` of `cfg` is >= lowest (the
    flag's name in the message: threads -> --threads; note says what a special value means)."""
    for name in names:
        value = getattr(cfg, name)
        if value < lowest:
            raise StageError(f"--{name.replace('_', '-')} must be >= {lowest}{note}, got {value}")


def default_run_dir(profile: str) -> Path:
    return Path("results") / profile


def numpy_dispatch() -> list[str]:
    """The targets of numpy's run-time dispatch that this CPU supports (beyond numpy's baseline),
    e.g. ['X86_V3']; [] where this numpy build does not say."""
    try:
        from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__
    except ImportError:
        return []
    return [t for t in __cpu_dispatch__ if __cpu_features__.get(t)]


def array_kernels() -> str:
    """The vector kernels numpy, its OpenBLAS and the C library's libm picked for this CPU, e.g.
    "numpy 2.4.6 (X86_V3); OpenBLAS Haswell; glibc 2.36 (FMA)": the simulation's last bits depend
    on them (scripts/host_kernels.py; glibc's libm runs its FMA code where the CPU has FMA and
    AVX2). Parts that this numpy build or C library does not expose are left out."""
    import ctypes
    import platform

    found = numpy_dispatch()
    parts = [f"numpy {np.__version__} ({found[-1] if found else 'baseline'})"]
    for lib in sorted((Path(np.__file__).parent.parent / "numpy.libs").glob("libscipy_openblas*.so*")):
        try:
            corename = ctypes.CDLL(str(lib)).scipy_openblas_get_corename64_
        except (OSError, AttributeError):
            continue
        corename.restype = ctypes.c_char_p
        parts.append(f"OpenBLAS {corename().decode()}")
        break
    libc, version = platform.libc_ver()
    if libc == "glibc" and version:
        flags = set(_cpuinfo().split())
        parts.append(f"glibc {version} ({'FMA' if {'fma', 'avx2'} <= flags else 'no FMA'})")
    return "; ".join(parts)


def machine() -> str:
    """The CPU, the torch build and the array kernels a training ran on (its weights depend on
    them in the last bits, and a closed loop can amplify those: docs/WEIGHTS.md "What a seed is
    made of"), e.g. "AMD EPYC; torch 2.13.0+cpu (AVX2); numpy 2.4.6 (X86_V3); OpenBLAS Haswell;
    glibc 2.36 (FMA)"."""
    import torch
    return (f"{cpu_name()}; torch {torch.__version__} ({torch.backends.cpu.get_cpu_capability()}); "
            f"{array_kernels()}")


@functools.cache
def _cpuinfo() -> str:
    """/proc/cpuinfo's text ('' where there is none), read once."""
    try:
        return Path("/proc/cpuinfo").read_text()
    except OSError:
        return ""


def cpu_name() -> str:
    """The CPU's model name (/proc/cpuinfo), else what the platform says."""
    import platform
    for line in _cpuinfo().splitlines():
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return platform.processor() or platform.machine()


def git_revision() -> str:
    """The repository's HEAD commit (with '+dirty' for local changes), or 'unknown'."""
    root = Path(__file__).resolve().parent.parent
    try:
        rev = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True,
                             text=True, timeout=5).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root,
                               capture_output=True, text=True, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return (rev or "unknown") + ("+dirty" if dirty else "")


def git_show(commit: str, path: str) -> str | None:
    """A repository file's text as `commit` holds it (a result kept from an earlier regeneration),
    from the clone's history; None where the clone lacks that commit or the commit that file."""
    root = Path(__file__).resolve().parent.parent
    out = subprocess.run(["git", "-C", str(root), "show", f"{commit}:{path}"], capture_output=True, text=True)
    return None if out.returncode else out.stdout


def load_script(path: Path | str, name: str) -> Any:
    """A stage (01_collect.py ...) or a script of scripts/ as a module, which `import` cannot reach
    (a name that starts with a digit, a folder that is no package). Registered in sys.modules under
    `name` before it runs, so that dataclasses defined in it resolve their own module."""
    import importlib.util
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise StageError(f"cannot load {path} as a module")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def ensure_writable_dir(path: Path) -> Path:
    """Create `path` (and parents) or raise StageError saying why it cannot be written."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = tempfile.NamedTemporaryFile(dir=path, prefix=".probe", delete=True)
        probe.close()
    except OSError as err:
        raise StageError(f"cannot write to {path}: {err.strerror or err}") from None
    return path


def write_atomic(path: Path, write: Callable[[Path], None]) -> Path:
    """write(tmp) to a temporary file beside path, then rename it onto path: a reader never sees a
    half-written file, and a crash leaves the old one (or none)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix="." + path.name, suffix=".tmp")
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        write(tmp_path)
        os.replace(tmp_path, path)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()
    return path


def write_text(path: Path, text: str) -> Path:
    return write_atomic(path, lambda p: p.write_text(text))


def write_json(path: Path, obj: Any) -> Path:
    return write_text(path, json.dumps(obj, indent=2, sort_keys=True, default=_json_default) + "\n")


def _json_default(obj: Any) -> Any:
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.floating,)):
        return float(obj)
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def write_npz(path: Path, **arrays: Any) -> Path:
    """np.savez_compressed, atomically (the temporary file keeps the .npz suffix numpy wants)."""
    def _write(p: Path) -> None:
        with open(p, "wb") as f:
            np.savez_compressed(f, **arrays)
    return write_atomic(path, _write)


def write_csv(path: Path, frame: "Any") -> Path:
    """Write a pandas DataFrame atomically."""
    return write_atomic(path, lambda p: frame.to_csv(p, index=False))


@contextmanager
def folder_in_place(final: Path) -> Iterator[Path]:
    """Write a folder under a temporary name beside `final` (`.<name>.partial`), and rename it
    into place (replacing the old one) only when the block completes: a crash or an interrupt
    leaves the previous folder, or none, and no half-written one."""
    tmp = final.parent / f".{final.name}.partial"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    try:
        yield tmp
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if final.exists():
        shutil.rmtree(final)
    os.replace(tmp, final)


def pyplot():
    """matplotlib.pyplot on the headless Agg backend (imported on first use: stages that draw
    nothing do not pay matplotlib's import time)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def save_figure(path: Path, fig: "Any") -> Path:
    """Save a matplotlib figure atomically as PNG and close it."""
    import matplotlib.pyplot as plt

    def _write(p: Path) -> None:
        fig.savefig(p, format="png", dpi=110, bbox_inches="tight")
    try:
        return write_atomic(path, _write)
    finally:
        plt.close(fig)


def read_json(path: Path) -> Any:
    path = Path(path)
    if not path.exists():
        raise StageError(f"missing file {path} (run the earlier stage first)")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise StageError(f"{path} is not valid JSON: {err}") from None


def read_jsonl(path: Path) -> list[dict]:
    """The rows of a JSON-lines record (03_train.py's log.jsonl), blank lines skipped."""
    path = Path(path)
    if not path.exists():
        raise StageError(f"missing file {path} (run the earlier stage first)")
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def last_validation(log_path: Path) -> dict:
    """The last validation row of a training log (03_train.py's log.jsonl): the loss terms on the
    validation windows at the end of training, which the grid, the ablation and the objective read."""
    val = [r for r in read_jsonl(log_path) if r["split"] == "val"]
    if not val:
        raise StageError(f"{log_path} has no validation pass")
    return val[-1]
