"""Every fault test has a deadline of its own (pytest-timeout, thread method: the imports
inside also run under SIGALRM deadlines)."""

from __future__ import annotations

import pytest


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if "faults" in str(item.path) and item.get_closest_marker("timeout") is None:
            item.add_marker(pytest.mark.timeout(180))
