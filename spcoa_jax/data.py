"""Where the shared datasets live: one setting, ``SPCOA_DATA`` (default ``../shared/datasets``)."""

from __future__ import annotations

import os
from pathlib import Path

DATA_ENV = "SPCOA_DATA"
REQUIRE_ENV = "SPCOA_REQUIRE_DATA"
HOW_TO_GET = ("set SPCOA_DATA to a folder holding SpCoDataset/, julius/ and maps/ "
              "(the SpCoDataset is public: EmergentSystemLabStudent/SpCoDataset)")


def data_root() -> Path:
    """The datasets folder: ``$SPCOA_DATA`` or ``../shared/datasets`` beside the project root."""
    env = os.environ.get(DATA_ENV)
    if env:
        return Path(env)
    return Path(__file__).resolve().parent.parent.parent / "shared" / "datasets"


def dataset_path(*parts: str) -> Path:
    """A path inside the datasets folder (not checked for existence)."""
    return data_root().joinpath(*parts)


def sigverse_v2() -> Path:
    return dataset_path("SpCoDataset", "SIGVerseV2")
