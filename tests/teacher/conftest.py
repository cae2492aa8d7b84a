"""Shared fixture: a tiny real teacher trained once per session through the `quick` pipeline."""

from __future__ import annotations

import pytest
from tiny_teacher import run_quick


@pytest.fixture(scope="session")
def tiny_runs(tmp_path_factory):
    """teacher -> rollouts -> saliency -> masking of the tiny quick pipeline (real training)."""
    root = tmp_path_factory.mktemp("runs")
    return root, run_quick(root, ["masking"])
