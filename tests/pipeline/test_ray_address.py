"""A Ray cluster address with nothing listening is one line within seconds (issue 24: 40 s, then 43 lines)."""

import socket
import time

import pytest

from synth.errors import ConfigError
from synth.pipeline.ray_executor import CONNECT_TIMEOUT_S, RayExecutor


def _closed_port() -> int:
    with socket.socket() as s:  # a port that was free a moment ago: nothing listens on it
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_nothing_listening_is_one_line_before_ray_is_even_imported():
    port = _closed_port()
    t0 = time.monotonic()
    with pytest.raises(ConfigError, match=rf"^--address ray://127.0.0.1:{port}: no Ray cluster answers there "
                                          r"\(Connection refused\); start one \(`ray start --head`\)"):
        RayExecutor(address=f"ray://127.0.0.1:{port}")
    assert time.monotonic() - t0 < CONNECT_TIMEOUT_S


def test_an_address_without_a_port_is_refused_in_one_line():
    with pytest.raises(ConfigError, match=r"--address ray://head: expected ray://HOST:PORT"):
        RayExecutor(address="ray://head")
