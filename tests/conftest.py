"""Fixtures for every test folder: the shared Middlebury data (the stereo and evaluate tests).

Helpers are importable modules in :mod:`tests.helpers` (synthetic pairs:
:mod:`tests.helpers.stereo_pairs`), not fixtures or names in a conftest."""

from __future__ import annotations

from pathlib import Path

import pytest

DATA = Path(__file__).resolve().parents[1] / "../shared/data/middlebury"


@pytest.fixture(scope="session")
def middlebury_root() -> Path:
    if not (DATA / "MiddEval3").is_dir():
        pytest.skip(f"shared Middlebury data not found at {DATA}")
    return DATA
