"""The chapter's internal inconsistencies: the bound, least entropy and parameter count the section computes."""

import numpy as np
import pytest

from synth.report.inconsistencies import band_entropy_floor, inconsistencies_section, stated_cnn_params


def test_usage_band_bounds_the_usage_entropy():
    assert band_entropy_floor(6) == pytest.approx(-(0.4 * np.log(0.4) + 0.2 * np.log(0.2) + 4 * 0.1 * np.log(0.1)))
    assert band_entropy_floor(3) == pytest.approx(-(2 * 0.4 * np.log(0.4) + 0.2 * np.log(0.2)))


def test_the_stated_pixel_cnn_has_the_parameters_counted_by_hand():
    """4x84x84 frames: conv 32 8x8 s4 -> 20x20, conv 64 4x4 s2 -> 9x9, conv 64 3x3 s1 -> 7x7, linear 256;
    a unit adds an 8-way policy head and a value head, the router a 64-wide MLP to K=6 and a value head."""
    encoder = (4 * 8 * 8 * 32 + 32) + (32 * 4 * 4 * 64 + 64) + (64 * 3 * 3 * 64 + 64) + (64 * 7 * 7 * 256 + 256)
    unit = encoder + (256 * 8 + 8) + (256 + 1)
    router = encoder + (256 * 64 + 64) + (64 * 6 + 6) + (256 + 1)
    assert stated_cnn_params(6) == (unit, 6 * unit + router)


def test_the_section_reads_the_chapter_from_paper_yaml():
    text = "\n".join(inconsistencies_section())
    assert "mean call as 10.2-11.0 steps (mean 10.6)" in text  # Table 5.10's per-env calls, its mean row
    assert "forced returns are 2.8-9.1% (mean 5.6%)" in text
    assert f"at least {band_entropy_floor(6):.3f} nats" in text and "gives 0.72-0.94 (mean 0.85)" in text
    assert f"{stated_cnn_params(6)[1]:,}" in text and "74.2M parameters" in text
