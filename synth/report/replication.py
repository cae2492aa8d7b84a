"""The verdict table of the replication study (issue 16): filled in below."""

from __future__ import annotations


def replication_section(ctx) -> list[str]:
    """The verdict table of a pipeline with ``report.replication`` (none otherwise)."""
    return []
