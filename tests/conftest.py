"""Shared fixtures: where the datasets are, and how their absence is handled; the compilation
cache of the test run.

On a user's machine without the data, data tests skip with a reason that says how to get it;
with ``SPCOA_REQUIRE_DATA=1`` (set by ``.ci/run``) the same absence is a failure.

The tests keep their compiled programs in a persistent cache of their own,
``.pytest_cache/jax`` in the repository (or ``$SPCOA_CACHE``; ``SPCOA_CACHE=off`` runs without),
turned on here, before anything compiles, so that a second run loads what the first compiled.
The pytest-xdist workers share it, and so do the ``spcoa`` commands the tests run, in process or
not (they read ``SPCOA_CACHE``, set here).
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from spcoa_jax.cache import CACHE_ENV, enable_compilation_cache
from spcoa_jax.data import HOW_TO_GET, REQUIRE_ENV, data_root

TEST_CACHE = Path(__file__).resolve().parent.parent / ".pytest_cache" / "jax"
os.environ.setdefault(CACHE_ENV, str(TEST_CACHE))
enable_compilation_cache()


def _need(path):
    if path.exists():
        return path
    message = f"dataset missing: {path} ({HOW_TO_GET})"
    if os.environ.get(REQUIRE_ENV) == "1":
        pytest.fail(message)
    pytest.skip(message)


@pytest.fixture(scope="session")
def datasets():
    """The datasets folder (``SPCOA_DATA``, default ``../shared/datasets``)."""
    return _need(data_root())


@pytest.fixture(scope="session")
def sigverse_path(datasets):
    return _need(datasets / "SpCoDataset" / "SIGVerseV2")


@pytest.fixture(scope="session")
def cc4f_path(datasets):
    return _need(datasets / "SpCoDataset" / "CC4F_turtlebot2")


@pytest.fixture(scope="session")
def julius_path(datasets):
    return _need(datasets / "julius")


@pytest.fixture(scope="session")
def step30_path(julius_path):
    return _need(julius_path / "albertB-step30")


@pytest.fixture(scope="session")
def willow_yaml(datasets):
    return _need(datasets / "maps" / "willow" / "willow-2010-02-18-0.10.yaml")


def pytest_collection_modifyitems(items):
    """Files holding a ``slow`` test first, the rest in their usual order: with one worker per
    core (``-n auto --dist loadfile``) the long files then run beside the short ones instead of
    after them (longest job first)."""
    slow = {item.path for item in items if item.get_closest_marker("slow")}
    items.sort(key=lambda item: item.path not in slow)
