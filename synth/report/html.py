"""REPORT.html beside REPORT.md: the same tables (sortable), the figures, and an episode viewer.

One self-contained file: the Markdown of the report rendered to HTML, a few lines of inline
JavaScript that sort a table by the column clicked, and a per-episode viewer of every
evaluate (and demo) run's call traces (``traces.json``): the acting unit at each step as a
timeline, the call stack over it (one band per depth, bars coloured by unit as in every figure of
the report, forced returns marked), and a step slider that names the acting unit and the stack at that step. Evaluate runs
store no frames, so the timeline is drawn from the traces. Nothing is fetched: no script, font
or style from the network; figures are the PNG files beside the report.
"""

from __future__ import annotations

import html
import json
from pathlib import Path

from synth.artifacts import load_json
from synth.report.context import ReportContext
from synth.report.style import ROUTER_COLOUR, UNIT_COLOURS

#: Stages whose runs carry ``traces.json`` the viewer shows.
TRACE_STAGES = ("evaluate", "demo")
#: Episodes per run put in the viewer (traces.json keeps at most 20).
MAX_EPISODES = 20


def viewer_data(ctx: ReportContext) -> list[dict]:
    """The viewer's runs: node, key and episodes (acting units per step, calls) from each run's traces.json."""
    runs = []
    for node, run in ctx.runs.items():
        if run.stage not in TRACE_STAGES or "traces.json" not in run.held:  # a receipt over the cap has none
            continue
        episodes = []
        for ep in load_json(run.path / "traces.json")[:MAX_EPISODES]:
            calls = [[c["unit"], c["depth"], c["start_step"], c.get("duration", 0), c.get("ended") or "open"]
                     for c in ep.get("calls", [])]
            episodes.append({"episode": ep.get("episode"), "acting": ep.get("acting", []), "calls": calls})
        if episodes:
            runs.append({"node": node, "key": run.key[:12], "episodes": episodes})
    return runs


def write_html(ctx: ReportContext, md_lines: list[str]) -> Path:
    """Write ``REPORT.html`` into the report's folder from its Markdown lines and its runs' traces."""
    import markdown

    body = markdown.markdown("\n".join(md_lines), extensions=["tables", "fenced_code"])
    data = json.dumps(viewer_data(ctx)).replace("</", "<\\/")
    title = html.escape(f"synth report {ctx.dest.name}")
    page = (_PAGE.replace("@TITLE@", title).replace("@BODY@", body).replace("@DATA@", data)
            .replace("@STYLE@", _STYLE).replace("@SCRIPT@", _SCRIPT.replace("@PALETTE@", json.dumps(list(UNIT_COLOURS))).replace("@ROUTER@", ROUTER_COLOUR)))
    path = ctx.dest / "REPORT.html"
    path.write_text(page)
    return path


_PAGE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta http-equiv="Content-Security-Policy" content="default-src 'none'; img-src 'self' file: data:; style-src 'unsafe-inline'; script-src 'unsafe-inline'">
<title>@TITLE@</title><style>@STYLE@</style></head>
<body><main>
@BODY@
<h2 id="viewer-heading">Episode viewer</h2>
<p>Call traces of the evaluate runs (traces.json): the acting unit at each step, the call stack above it
(one band per depth; a red tick marks a forced return). Use the slider or the arrow keys to step.</p>
<section id="viewer">
<label>run <select id="v-run"></select></label> <label>episode <select id="v-episode"></select></label>
<label>step <input id="v-step" type="range" min="0" max="0" value="0"></label> <span id="v-info"></span>
<canvas id="v-canvas" width="960" height="200"></canvas>
<div id="v-legend"></div>
</section>
</main>
<script type="application/json" id="trace-data">@DATA@</script>
<script>@SCRIPT@</script>
</body></html>
"""

_STYLE = """
body { font: 15px/1.45 system-ui, sans-serif; margin: 0; color: #222; background: #fff; }
main { max-width: 1000px; margin: 0 auto; padding: 1em 2em 4em; }
table { border-collapse: collapse; margin: 1em 0; font-size: 13px; }
th, td { border: 1px solid #ccc; padding: 3px 7px; text-align: left; }
th { background: #f2f2f2; cursor: pointer; user-select: none; }
th.sorted-asc::after { content: " \\25B2"; } th.sorted-desc::after { content: " \\25BC"; }
img { max-width: 100%; } code { background: #f4f4f4; padding: 0 3px; }
pre { background: #f4f4f4; padding: 0.6em; overflow-x: auto; }
#viewer { border: 1px solid #ccc; padding: 0.8em; background: #fafafa; }
#v-canvas { display: block; margin-top: 0.6em; width: 100%; background: #fff; border: 1px solid #ddd; }
#v-legend span { display: inline-block; margin-right: 1em; } #v-legend i { display: inline-block; width: 12px; height: 12px; margin-right: 4px; vertical-align: middle; }
"""

_SCRIPT = r"""
"use strict";
// sortable tables: click a header to sort by that column (numbers by value, the rest as text)
function cellValue(td) {
  const t = td.textContent.trim(); const n = parseFloat(t.replace(/[^0-9eE+\-.]/g, " ").trim().split(" ")[0]);
  return /^[-+]?[0-9.]/.test(t) && !isNaN(n) ? n : t.toLowerCase();
}
document.querySelectorAll("table").forEach(function (table) {
  table.querySelectorAll("thead th").forEach(function (th, col) {
    th.addEventListener("click", function () {
      const asc = !th.classList.contains("sorted-asc");
      table.querySelectorAll("th").forEach(h => h.classList.remove("sorted-asc", "sorted-desc"));
      th.classList.add(asc ? "sorted-asc" : "sorted-desc");
      const body = table.tBodies[0]; const rows = Array.from(body.rows);
      rows.sort(function (a, b) {
        const x = cellValue(a.cells[col]), y = cellValue(b.cells[col]);
        const c = (typeof x === typeof y) ? (x < y ? -1 : x > y ? 1 : 0) : (typeof x === "number" ? -1 : 1);
        return asc ? c : -c;
      });
      rows.forEach(r => body.appendChild(r));
    });
  });
});
// episode viewer
const DATA = JSON.parse(document.getElementById("trace-data").textContent);
// unit s<i> has colour PALETTE[i], as in every figure of the report (synth/report/style.py); the router
// is grey; units with other names (a demo's scripted units) take the colours in the order they first act
const PALETTE = @PALETTE@, ROUTER = "@ROUTER@";
const colours = {};
let named = 0;
function colour(unit) {
  if (!(unit in colours)) {
    const m = /^s(\d+)$/.exec(unit);
    colours[unit] = unit === "router" ? ROUTER : PALETTE[(m ? +m[1] : named++) % PALETTE.length];
  }
  return colours[unit];
}
const runSel = document.getElementById("v-run"), epSel = document.getElementById("v-episode");
const stepIn = document.getElementById("v-step"), info = document.getElementById("v-info");
const canvas = document.getElementById("v-canvas"), legend = document.getElementById("v-legend");
function episode() { const r = DATA[runSel.value]; return r ? r.episodes[epSel.value] : null; }
function length(ep) { return Math.max(ep.acting.length, ...ep.calls.map(c => c[2] + c[3]), 1); }
function draw() {
  const ep = episode(); const g = canvas.getContext("2d");
  g.clearRect(0, 0, canvas.width, canvas.height);
  if (!ep) { g.fillStyle = "#888"; g.font = "14px sans-serif"; g.fillText("no evaluate runs with traces", 10, 30); return; }
  const n = length(ep), depth = Math.max(0, ...ep.calls.map(c => c[1])) + 1;
  const left = 70, w = canvas.width - left - 10, band = Math.min(36, (canvas.height - 70) / depth), sx = w / n;
  g.font = "12px sans-serif"; g.textBaseline = "middle";
  for (let d = 0; d < depth; d++) { g.fillStyle = "#555"; g.fillText("depth " + d, 4, 10 + band * d + band / 2); }
  ep.calls.forEach(function (c) {
    const [unit, d, start, dur, ended] = c; const x = left + start * sx, y = 10 + band * d;
    g.fillStyle = colour(unit); g.fillRect(x, y + 2, Math.max(dur * sx, 1.5), band - 4);
    if (ended === "forced" || ended === "depth_limit") { g.fillStyle = "#d00"; g.fillRect(x + dur * sx - 2, y, 3, band); }
  });
  const ay = 20 + band * depth; g.fillStyle = "#555"; g.fillText("acting", 4, ay + 12);
  ep.acting.forEach(function (u, t) { g.fillStyle = colour(u); g.fillRect(left + t * sx, ay, Math.max(sx, 1), 24); });
  const t = +stepIn.value; g.strokeStyle = "#000"; g.lineWidth = 2;
  g.beginPath(); g.moveTo(left + (t + 0.5) * sx, 4); g.lineTo(left + (t + 0.5) * sx, ay + 30); g.stroke();
  const stack = ep.calls.filter(c => c[2] <= t && t < c[2] + Math.max(c[3], 1)).sort((a, b) => a[1] - b[1]).map(c => c[0]);
  info.textContent = "step " + t + " / " + (n - 1) + ": acting " + (ep.acting[t] || "-") + "; stack " + (stack.join(" > ") || "-");
  legend.innerHTML = "";
  Object.keys(colours).sort().forEach(function (u) {
    const s = document.createElement("span"); const i = document.createElement("i");
    i.style.background = colours[u]; s.appendChild(i); s.appendChild(document.createTextNode(u)); legend.appendChild(s);
  });
}
function pickEpisode() { const ep = episode(); stepIn.max = ep ? length(ep) - 1 : 0; stepIn.value = 0; draw(); }
function pickRun() {
  epSel.innerHTML = "";
  (DATA[runSel.value] || {episodes: []}).episodes.forEach(function (ep, i) { epSel.add(new Option("episode " + ep.episode, i)); });
  pickEpisode();
}
DATA.forEach(function (r, i) { runSel.add(new Option(r.node + " (" + r.key + ")", i)); });
runSel.addEventListener("change", pickRun); epSel.addEventListener("change", pickEpisode); stepIn.addEventListener("input", draw);
document.addEventListener("keydown", function (e) {
  if (e.key === "ArrowRight") stepIn.value = +stepIn.value + 1; else if (e.key === "ArrowLeft") stepIn.value = +stepIn.value - 1; else return;
  draw();
});
pickRun();
"""
