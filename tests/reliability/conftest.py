"""The reliability campaign's slow checks run only when asked for with ``-m``.

The project's default ``addopts`` deselects ``slow``; ``-o addopts=""`` clears that, so without
this hook ``pytest tests/reliability -o addopts=""`` would also run the slow checks (about 6 min
more). With any ``-m`` expression pytest's own selection applies unchanged.
"""
from pathlib import Path

HERE = Path(__file__).resolve().parent


def pytest_collection_modifyitems(config, items):
    if config.getoption("markexpr"):
        return
    slow = [item for item in items if item.get_closest_marker("slow") and HERE in Path(str(item.path)).parents]
    if slow:
        config.hook.pytest_deselected(items=slow)
        items[:] = [item for item in items if item not in slow]
