"""Every test writes its test-split ledger lines into a temporary file, never into the checkout's
``benchmarks/test_ledger.jsonl`` (child processes inherit the variable)."""

from __future__ import annotations

import os

import pytest

from mesh.evaluate.test_ledger import ENV


@pytest.fixture(autouse=True, scope="session")
def _ledger_in_tmp(tmp_path_factory):
    before = os.environ.get(ENV)
    os.environ[ENV] = str(tmp_path_factory.mktemp("ledger") / "test_ledger.jsonl")
    yield
    if before is None:
        os.environ.pop(ENV, None)
    else:
        os.environ[ENV] = before
