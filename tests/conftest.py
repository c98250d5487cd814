"""Make the repository root importable (`from common import ...`) from every test."""
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


def pytest_collection_modifyitems(items):
    """The smoke run of the whole pipeline (tests/test_pipeline.py) takes about half the suite's
    time: run it first, so that with two workers (scripts/run_tests.sh) the other worker runs the
    rest beside it instead of waiting for it at the end."""
    items.sort(key=lambda item: item.path.name != "test_pipeline.py")  # a stable sort
