"""Every fault test has a deadline of its own: pytest-timeout's 180 s unless it sets its own
(``pytest.mark.timeout``), by the signal method (pyproject.toml), which fails that test alone
and lets the run go on. A test that arms SIGALRM itself (tests/_deadline.py) shares the one
timer: inside its block its own deadline bounds it. The Dask tests that kill workers run their
batch in a process of their own, killed past its bound (test_batch_faults._run_bounded)."""

from __future__ import annotations

import pytest


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    for item in items:
        if "faults" in str(item.path) and item.get_closest_marker("timeout") is None:
            item.add_marker(pytest.mark.timeout(180))
