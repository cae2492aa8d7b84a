"""REPORT.html: the report's tables (sortable), its figures and an episode viewer, checked in real Chromium."""

import io
import json
import re
import threading

import pytest

from synth.pipeline.runner import load_pipeline, run_pipeline
from synth.report.core import build_report

CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync"]


@pytest.fixture(scope="module")
def demo_report(tmp_path_factory):
    """Two runs of the hand-built demo graph (3 and 2 episodes) and their report."""
    tmp = tmp_path_factory.mktemp("html_report")
    (tmp / "demo2.yaml").write_text("stages:\n  demo: &d {env_id: MiniGrid-DoorKey-8x8-v0, episodes: 3, k_min: 2, k_max: 40}\n"
                                   "  demo_b: {<<: *d, stage: demo, episodes: 2}\n")
    pipe = load_pipeline(str(tmp / "demo2.yaml"), root=str(tmp / "runs"))
    run_pipeline(pipe, quiet=True)
    build_report(pipe, tmp / "reports")
    return tmp / "reports" / "demo2"


def test_html_holds_the_markdown_tables_and_the_traces(demo_report):
    page = (demo_report / "REPORT.html").read_text()
    md = (demo_report / "REPORT.md").read_text()
    assert page.count("<table>") == sum(line.startswith("|---") for line in md.splitlines()) >= 1
    data = json.loads(re.search(r'<script type="application/json" id="trace-data">(.*?)</script>', page, re.S).group(1))
    assert [r["node"] for r in data] == ["demo", "demo_b"]
    assert [len(r["episodes"]) for r in data] == [3, 2]
    run = next(p for p in (demo_report.parents[1] / "runs" / "demo").glob("*") if p.name.startswith(data[0]["key"]))
    traces = json.loads((run / "traces.json").read_text())
    assert data[0]["episodes"][0]["acting"] == traces[0]["acting"]
    assert not re.search(r'(src|href)="https?:', page)  # nothing to fetch
    from synth.report.style import UNIT_COLOURS

    assert f"const PALETTE = {json.dumps(list(UNIT_COLOURS))}, ROUTER = " in page  # unit s<i>: the figures' colour i


@pytest.mark.browser
def test_html_opens_in_chromium_offline_without_errors(demo_report, tmp_path):
    sync_api = pytest.importorskip("playwright.sync_api")
    from PIL import Image

    requests, errors, out = [], [], {}

    def browse():  # its own thread: the sync API refuses a thread where an asyncio loop runs (other tests')
        with sync_api.sync_playwright() as p:
            ctx = p.chromium.launch_persistent_context(str(tmp_path / "profile"), executable_path="/usr/bin/chromium",
                                                       headless=True, args=CHROMIUM_ARGS)
            try:
                page = ctx.new_page()
                page.on("request", lambda r: requests.append(r.url))
                page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
                page.on("pageerror", lambda e: errors.append(str(e)))
                page.goto((demo_report / "REPORT.html").as_uri())
                page.wait_for_load_state("load")
                out["runs"] = page.locator("#v-run option").count()
                out["episodes"] = page.locator("#v-episode option").count()
                page.fill("#v-step", "3")
                page.dispatch_event("#v-step", "input")
                out["info"] = page.inner_text("#v-info")
                out["shot"] = page.locator("#viewer").screenshot()
                table = page.locator("table").last  # provenance: one row per run
                table.locator("thead th").nth(0).click()  # ascending by node
                out["ascending"] = table.locator("tbody tr td:nth-child(1)").all_inner_texts()
                table.locator("thead th").nth(0).click()  # descending
                out["descending"] = table.locator("tbody tr td:nth-child(1)").all_inner_texts()
            except BaseException as exc:  # re-raised in the test's thread below
                out["error"] = exc
            finally:
                ctx.close()

    thread = threading.Thread(target=browse)
    thread.start()
    thread.join(timeout=180)
    if "error" in out:
        raise out["error"]
    assert out["runs"] == 2 and out["episodes"] == 3 and out["info"].startswith("step 3 / ")
    shot = Image.open(io.BytesIO(out["shot"])).convert("RGB")
    ascending, descending = out["ascending"], out["descending"]
    assert errors == []
    assert [u for u in requests if not u.startswith("file://")] == []
    colours = shot.getcolors(maxcolors=1 << 16)
    assert colours is None or len(colours) > 8  # a drawn timeline, not a blank panel
    assert ascending == ["demo", "demo_b"] and descending == ["demo_b", "demo"]
