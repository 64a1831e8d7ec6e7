"""The suite's one shared setting: which tests must not run beside each other when pytest-xdist spreads them.

The README's test command runs the suite on two processes (``-n 2``). Every test makes its own temporary
folders, free ports and simulators, so they may interleave, except Ray's: a local Ray and a ``ray start --head``
cluster share /tmp/ray on one machine, so the tests that start Ray all go to one worker (``--dist loadgroup``).
"""

import pytest

STARTS_RAY = {"test_campaign_cluster", "test_campaign_e2e", "test_campaign_engine", "test_campaign_startup"}


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.module is not None and item.module.__name__ in STARTS_RAY:
            item.add_marker(pytest.mark.xdist_group("ray"))
