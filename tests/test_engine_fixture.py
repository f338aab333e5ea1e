"""Bit identity: the covering runs of ``tests/engine_fixture.py`` give the committed records."""

import numpy as np
import pytest
from engine_fixture import FIXTURE, HHAT_DIR, NEEDS_HHAT, cases, records

CASES = cases()


@pytest.fixture(scope="module")
def stored() -> dict[str, np.ndarray]:
    with np.load(FIXTURE) as data:
        return {k: data[k] for k in data.files}


@pytest.mark.parametrize("name", sorted(CASES))
def test_records_bit_identical(name: str, stored: dict[str, np.ndarray]) -> None:
    if name in NEEDS_HHAT and not HHAT_DIR.is_dir():
        pytest.skip(f"original Ĥ models not found at {HHAT_DIR} (../shared/data/knox-mc-hhat)")
    expected = {k.split("/", 1)[1]: v for k, v in stored.items() if k.startswith(name + "/")}
    got = records(CASES[name])
    assert set(expected) <= set(got)  # fields added since the fixture are not compared
    for key, value in expected.items():
        assert got[key].dtype == value.dtype, key
        np.testing.assert_array_equal(got[key], value, err_msg=f"{name}: {key}")
