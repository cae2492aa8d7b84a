"""Form phases and regime/phase alignment (route 1 on BrowserEnv), on hand-made sequences."""

import numpy as np
import pytest

from synth.regimes.browser import form_phases, nmi
from synth.saliency.browser import pooled


def test_form_phases_by_hand():
    starts = np.array([1, 0, 0, 0, 0, 1, 0, 0], bool)
    focus = np.array([0, 0, 1, 1, 1, 1, 1, 0], bool)
    typed = np.array([0, 1, 0, 1, 0, 0, 1, 0], bool)  # typing while unfocused (step 1) does not count
    assert form_phases(starts, focus, typed).tolist() == [0, 0, 1, 1, 2, 1, 1, 2]


def test_nmi_bounds():
    a = np.array([0, 0, 1, 1, 2, 2])
    assert nmi(a, a) == pytest.approx(1.0)
    assert nmi(a, np.array([5, 5, 7, 7, 9, 9])) == pytest.approx(1.0)  # names do not matter
    assert nmi(np.array([0, 1, 0, 1]), np.array([0, 0, 1, 1])) == pytest.approx(0.0)


def test_pooled_sums_channels_and_averages_blocks():
    maps = np.zeros((1, 3, 4, 4))
    maps[0, :, 0, 0] = 1.0  # one pixel, every channel
    out = pooled(maps, 2)
    assert out.shape == (1, 2, 2) and out[0, 0, 0] == pytest.approx(3 / 4) and out[0, 1, 1] == 0
