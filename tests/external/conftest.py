"""External demonstration data (../shared/datasets): found through WAMCTL_DATASETS, skipped
with the reason when absent."""

import pytest

from learning.datasets import DATASETS_ENV, datasets_root


@pytest.fixture(scope="session")
def data_root():
    root = datasets_root()
    if not root.is_dir():
        pytest.skip(f"external datasets not found at {root} (set {DATASETS_ENV})")
    return root


@pytest.fixture(scope="session")
def epfl(data_root):
    if not (data_root / "epfl_lasa").is_dir():
        pytest.skip(f"{data_root / 'epfl_lasa'} not found")
    return data_root


@pytest.fixture(scope="session")
def lasa(data_root):
    if not (data_root / "lasa_handwriting").is_dir():
        pytest.skip(f"{data_root / 'lasa_handwriting'} not found")
    return data_root
