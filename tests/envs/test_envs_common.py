"""Pure tests of the shared pointer / fovea / action code (no browser)."""

import numpy as np
import pytest
from gymnasium import spaces

from synth.envs.common import (
    CURSOR_OUTLINE,
    ActionCodec,
    draw_cursor,
    foveate,
    key_op,
    observation_space,
    relative_ops,
)


def test_foveate_centres_on_cursor_and_pads():
    img = np.arange(5 * 7, dtype=np.uint8).reshape(5, 7, 1)
    crop = foveate(img, 3, 2, 3, 3)
    assert crop[1, 1, 0] == img[2, 3, 0]
    assert crop[..., 0].tolist() == img[1:4, 2:5, 0].tolist()
    corner = foveate(img, 0, 0, 4, 4)  # top-left = (-2, -2)
    assert corner.shape == (4, 4, 1)
    assert corner[:2].sum() == 0 and corner[:, :2].sum() == 0
    assert corner[2, 2, 0] == img[0, 0, 0]
    far = foveate(img, 100, 100, 3, 3)
    assert far.shape == (3, 3, 1) and far.sum() == 0


def test_draw_cursor_hotspot_and_clipping():
    frame = np.full((30, 30, 3), 128, np.uint8)
    draw_cursor(frame, 5, 6)
    assert (frame[6, 5] == 0).all()  # hotspot is outline (black)
    assert (frame[0:6] == 128).all()  # nothing above the hotspot
    held = np.full((30, 30, 3), 128, np.uint8)
    draw_cursor(held, 5, 6, held=True)
    assert (held == (255, 64, 64)).all(axis=-1).any()
    edge = np.zeros((10, 10, 3), np.uint8)
    draw_cursor(edge, 8, 8)  # partly outside: clipped, no error
    draw_cursor(edge, -50, -50)
    assert CURSOR_OUTLINE[0, 0]


def test_relative_codec_nudges_clamp_and_ops():
    codec = ActionCodec.build("relative", (100, 80), 10, 50, ["Tab", "alice"])
    assert codec.space == spaces.Discrete(8 + 5 + 2)
    assert codec.decode(2, (50, 40))[0] == (60, 40)  # right
    assert codec.decode(7, (50, 40))[0] == (40, 30)  # up-left
    assert codec.decode(6, (3, 40))[0] == (0, 40)  # clamped at the left edge
    assert codec.decode(3, (99, 79))[0] == (99, 79)  # clamped bottom-right
    names = codec.names()
    assert names[8:] == ["click", "press", "release", "scroll_up", "scroll_down", "key:Tab", "type:alice"]
    pos, op = codec.decode(12, (5, 5))
    assert pos == (5, 5) and op.kind == "scroll" and op.dy == 50
    with pytest.raises(ValueError, match="outside Discrete"):
        codec.decode(15, (0, 0))


def test_absolute_codec_grid_maps_to_cell_centres():
    codec = ActionCodec.build("absolute", (100, 80), 10, 50, [], grid=(10, 8))
    assert codec.space == spaces.MultiDiscrete([10, 8, 5])
    pos, op = codec.decode(np.array([0, 0, 0]), (50, 50))
    assert pos == (5, 5) and op.kind == "click"
    pos, op = codec.decode([9, 7, 4], (0, 0))
    assert pos == (95, 75) and op.kind == "scroll" and op.dy > 0
    pixel = ActionCodec.build("absolute", (100, 80), 10, 50, [])
    assert pixel.space == spaces.MultiDiscrete([100, 80, 5])
    assert pixel.decode([37, 21, 1], (0, 0))[0] == (37, 21)
    with pytest.raises(ValueError, match="outside"):
        pixel.decode([100, 0, 0], (0, 0))


def test_bad_modes_suggest_the_closest_name():
    with pytest.raises(ValueError, match="Did you mean: `zoomed`"):
        observation_space("zoomd", (10, 10), (10, 10))
    with pytest.raises(ValueError, match="Did you mean: `relative`"):
        ActionCodec.build("relativ", (10, 10), 1, 1, [])
    with pytest.raises(ValueError, match="cursor_step"):
        relative_ops(0, 1, [])
    with pytest.raises(ValueError, match="non-empty"):
        key_op("")


def test_observation_spaces_are_exact_uint8_hwc():
    full = observation_space("full", (160, 120), (96, 96))
    assert full.shape == (120, 160, 3) and full.dtype == np.uint8
    both = observation_space("both", (160, 120), (64, 48))
    assert isinstance(both, spaces.Dict)
    assert both["zoomed"].shape == (48, 64, 3) and both["full"].shape == (120, 160, 3)
    assert key_op("Enter").kind == "key" and key_op("x").kind == "type"
