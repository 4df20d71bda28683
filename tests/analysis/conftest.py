"""Shared fixtures: one paper-like synthetic study analysed once per session."""

from __future__ import annotations

import pytest

from mesh.analysis.report import analyze
from mesh.analysis.synthetic import demo_study


@pytest.fixture(scope="session")
def demo_tables():
    return demo_study(40, seed=7)


@pytest.fixture(scope="session")
def demo_report(demo_tables, tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    return out, analyze(demo_tables, out)
