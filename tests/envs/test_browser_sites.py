"""The seeded web and the local server (no browser)."""

import http.client
import urllib.parse

import gymnasium as gym
import numpy as np
import pytest

import synth.envs  # noqa: F401  (registers the ids)
from synth.envs.browser.server import LocalWebServer
from synth.envs.browser.sites import TASK_HOST, generate_web
from synth.envs.browser.tasks import FormTask, make_task
from synth.errors import ConfigError


def test_same_seed_same_web_different_seed_different_web():
    a, b, c = generate_web(3), generate_web(3), generate_web(4)
    assert a.pages == b.pages
    assert a.pages != c.pages
    assert len(generate_web(0, n_domains=6, pages_per_domain=2).hosts) == 6
    with pytest.raises(ValueError, match="n_domains"):
        generate_web(0, n_domains=0)


def _request(port, method, url, body=None, host=None):
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=5)
    headers = {"Content-Type": "application/x-www-form-urlencoded"} if body else {}
    conn.request(method, url, body=body, headers=headers)
    resp = conn.getresponse()
    data = resp.read()
    conn.close()
    return resp.status, resp.getheader("Location"), data


def test_server_serves_pages_records_forms_and_refuses_foreign_hosts(tmp_path):
    web = generate_web(1)
    task = FormTask(4)  # two pages
    ep = task.setup(web, np.random.default_rng(0))
    srv = LocalWebServer(web)
    try:
        status, _, body = _request(srv.port, "GET", "http://news.synth.test/")
        assert status == 200 and b"<a href=" in body
        form = web.forms[ep.goal["form_id"]]
        values = ep.goal["values"]
        for page, fields in enumerate(form.pages):
            data = urllib.parse.urlencode({f.name: values[f.name] for f in fields})
            status, loc, _ = _request(
                srv.port, "POST", f"http://{TASK_HOST}/submit/{form.form_id}/{page}", data
            )
            assert status == 303
        assert loc == f"/done/{form.form_id}"
        (sub,) = srv.submissions()
        assert sub.values == values
        status, _, _ = _request(srv.port, "GET", "http://example.com/")
        assert status == 403 and srv.blocked == ["GET http://example.com/"]
    finally:
        srv.close()


def test_static_folder_cannot_escape(tmp_path):
    (tmp_path / "site").mkdir()
    (tmp_path / "site" / "index.html").write_text("<p>mine</p>")
    (tmp_path / "secret.txt").write_text("no")
    srv = LocalWebServer(generate_web(0), folder=tmp_path / "site")
    try:
        assert _request(srv.port, "GET", "http://local.synth.test/")[0] == 200
        assert _request(srv.port, "GET", "http://local.synth.test/../secret.txt")[0] in (403, 404)
        assert _request(srv.port, "GET", "http://local.synth.test/%2e%2e/secret.txt")[0] in (403, 404)
    finally:
        srv.close()


def test_task_names_and_levels_are_checked():
    with pytest.raises(ConfigError, match="Did you mean: `form`"):
        make_task("from")
    with pytest.raises(ConfigError, match="levels 0..4"):
        make_task("form", 7)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"observaton_mode": "zoomed"}, "unknown argument 'observaton_mode'. Did you mean: `observation_mode`"),
        ({"observation_mode": "zoom"}, "unknown observation_mode 'zoom'.* Did you mean: `zoomed`"),
        ({"task": "frm"}, "unknown task 'frm'.* Did you mean: `form`"),
        ({"reward_weights": {"pages": 1.0}}, "unknown reward weight 'pages'.* Did you mean: `page`"),
        ({"task": "form", "level": 9}, "task 'form' has levels 0..4, got level=9"),
        ({"max_steps": 0}, "max_steps must be positive, got 0"),
        ({"n_domains": 99}, r"n_domains must be in 1\.\.\d+, got 99"),
    ],
)
def test_bad_env_kwargs_are_config_errors(kwargs, message):
    # refused while the config is built, before any Chromium is looked for
    with pytest.raises(ConfigError, match=message):
        gym.make("BrowserEnv-v0", **kwargs)
