"""Shared fixture: a tiny real teacher and its D, saliency and masking runs (quick pipeline)."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "teacher"))
from tiny_teacher import run_quick  # noqa: E402


@pytest.fixture(scope="session")
def tiny_runs(tmp_path_factory):
    """teacher -> rollouts -> saliency -> masking of the tiny quick pipeline (real training)."""
    root = tmp_path_factory.mktemp("runs")
    return root, run_quick(root, ["masking"])
