"""The web leaderboard: one self-contained static page (``index.html``) from a leaderboard run.

The page needs nothing from outside (no CDN, no fetch; inline CSS, JS and SVG; the data embedded
as JSON in ``<script id="leaderboard-data" type="application/json">``), so it works from
``file://``. It shows the main, per-scenario, robustness and recovery tables (every column sortable by a
click on its head, tier and verified badges, CI bars), the rejection curve and the gap traces on
the paper scenarios as inline SVG, and the provenance of every entry. The table columns come
from the ranking entries themselves (``table_columns``): a key added to ``summarize_agent``'s
dicts appears as a column without a change here. ``screenshot`` renders the page with a
headless Chromium (``maglev-bench leaderboard --screenshot``).
"""

from __future__ import annotations

import html
import json
import math
import shutil
import subprocess
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from maglev_gym.benchmark import entries as stored
from maglev_gym.benchmark.leaderboard import RANKING_RULE, LeaderboardResult
from maglev_gym.common.errors import UserInputError
from maglev_gym.common.files import json_safe

FIRST_COLUMNS = ("rank", "agent", "information")
"""Columns shown first, in this order; the rest follow in the summary's own key order."""
SKIPPED = ("per_scenario", "privileged")
"""Summary keys that are no column (``per_scenario`` has its own table; ``privileged`` is the
``information`` badge)."""
PALETTE = ("#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2",
           "#17becf", "#7f7f7f", "#bcbd22")
CHROMIUM = ("chromium", "chromium-browser", "google-chrome")
"""Browser executables ``screenshot`` looks for on the PATH."""
CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                  "--no-first-run", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--hide-scrollbars")
"""Flags of a headless Chromium on a closed network (without the network ones it hangs)."""


def _is_ci(value: Any) -> bool:
    return isinstance(value, Mapping) and "mean" in value


def _is_interval(value: Any) -> bool:
    return isinstance(value, Mapping) and {"value", "low", "high"} <= set(value)


def _comparison(v: Mapping[str, Any]) -> str:
    """A paired comparison with the agent ranked above, as the table's text."""
    d = v.get("difference") or {}
    diff = f"{d.get('mean', float('nan')):+.3g} \u00b1 {d.get('ci95', float('nan')):.3g}"
    return (f"tied with #{v.get('rank')} {v.get('agent')} ({diff})" if v.get("tied")
            else f"behind #{v.get('rank')} ({diff})")


def flatten(summary: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """A ranking entry as ``{column key: value}``: a ``{mean, ci95, ...}`` dict is one CI value,
    a ``{value, low, high, ...}`` dict (a bootstrap interval) one interval value, a paired
    comparison (``{agent, rank, difference, tied}``) one text, other dicts are flattened with
    dotted keys, lists and ``SKIPPED`` keys are left out."""
    out: dict[str, Any] = {}
    for k, v in summary.items():
        key = prefix + str(k)
        if not prefix and k in SKIPPED:
            continue
        if _is_ci(v):
            out[key] = {"mean": v.get("mean"), "ci95": v.get("ci95")}
        elif _is_interval(v):
            out[key] = {"mean": v["value"], "low": v["low"], "high": v["high"]}
        elif isinstance(v, Mapping) and "tied" in v:
            out[key] = _comparison(v)
        elif isinstance(v, Mapping):
            out.update(flatten(v, key + "."))
        elif not isinstance(v, (list, tuple)):
            out[key] = v
    return out


def _label(key: str) -> str:
    return key.removeprefix("metrics.").replace("_", " ").replace(".", " ")


def table_columns(flat_rows: Sequence[Mapping[str, Any]]) -> list[dict[str, str]]:
    """The columns of a table of flattened entries: key, head and kind (``ci``, ``number``,
    ``bool`` or ``text``), ``FIRST_COLUMNS`` first."""
    keys = list(dict.fromkeys(k for r in flat_rows for k in r))
    keys = [k for k in FIRST_COLUMNS if k in keys] + [k for k in keys if k not in FIRST_COLUMNS]
    columns = []
    for k in keys:
        values = [r[k] for r in flat_rows if r.get(k) is not None]
        if values and all(_is_ci(v) for v in values):
            kind = "ci"
        elif values and all(isinstance(v, bool) for v in values):
            kind = "bool"
        elif values and all(isinstance(v, (int, float)) for v in values):
            kind = "number"
        else:
            kind = "text"
        columns.append({"key": k, "head": _label(k), "kind": kind})
    return columns


def _table(summaries: Sequence[Mapping[str, Any]], result: LeaderboardResult,
           extra: Mapping[str, Sequence[Mapping[str, Any]]] | None = None) -> dict[str, Any]:
    rows = []
    for i, e in enumerate(summaries):
        flat = flatten(e)
        for key, values in (extra or {}).items():
            flat[key] = values[i]
        rows.append(flat)
    verified = [e["agent"] in result.verified for e in summaries]  # the ledger's, not the file's
    return {"columns": table_columns(rows), "rows": rows, "verified": verified}


def _per_scenario(summaries: Sequence[Mapping[str, Any]], names: Sequence[str],
                  metric: str) -> dict[str, list[Any]]:
    return {f"{n}": [e["per_scenario"].get(n, {}).get(metric) for e in summaries] for n in names}


def stress_table(stress: Mapping[str, Any]) -> dict[str, Any]:
    """The breaking-point table of a ``maglev-bench stress`` report (``stress.json``): per agent
    and axis the table's text (``3 ms (x3)``), sorted by the margin (the bound where none)."""
    axes = list(stress["axes"])
    columns = [{"key": "agent", "head": "agent", "kind": "text"},
               {"key": "information", "head": "information", "kind": "text"}]
    columns += [{"key": a, "head": f"{a} ({stress['axes'][a].get('display_unit', '')})",
                 "kind": "keyed"} for a in axes]
    rows = []
    for label, agent in stress["agents"].items():
        row: dict[str, Any] = {"agent": label, "information": agent["information"]}
        for a in axes:
            bp = agent["axes"][a]["breaking_point"]
            key = bp["margin"] if bp.get("margin") is not None else bp.get("display_bound")
            row[a] = {"text": agent.get("table", {}).get(a, str(bp.get("display_bound"))),
                      "sort": key}
        rows.append(row)
    return {"columns": columns, "rows": rows, "verified": [False] * len(rows),
            "seeds": stress.get("seeds"), "created": (stress.get("run") or {}).get("created")}


def page_data(result: LeaderboardResult, stress: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Everything the page shows, as one JSON-ready dict (embedded in the page); ``stress``: a
    ``maglev-bench stress`` report to show beside the tables."""
    metric = result.suite.score.metric
    names = [s.name for s in result.scenarios]
    robust_names = [s.name for s in result.robustness]
    per_scenario = [{"rank": e["rank"], "agent": e["agent"], "information": e["information"]}
                    for e in result.entries]
    provenance = []
    for label, entry in result.stored.items():
        provenance.append({
            "agent": label, "status": result.entry_status.get(label, ""),
            "verified": label in result.verified, "spec": entry["agent"]["spec"],
            "kind": entry["agent"]["kind"], "agent_hash": entry["agent"]["hash"],
            "information": entry["information"], "created": entry["created"],
            "commit": entry["commit"], "env_version": entry["env_version"],
            "versions": entry["versions"], "hardware": entry["hardware"],
            "seeds": entry["suite"]["seeds"], "suite_hash": entry["suite"]["hash"]})
    any_entry = next(iter(result.stored.values()), None)
    return json_safe({
        "title": "maglev-gym leaderboard", "quick": result.quick,
        "suite": {"description": result.suite.description, "scenarios": names,
                  "robustness": robust_names, "seeds": result.seeds,
                  "steps": result.scenarios[0].steps, "score_metric": metric,
                  "hash": any_entry["suite"]["hash"] if any_entry else None,
                  "scenario_hashes": any_entry["scenario_hashes"] if any_entry else {}},
        "ranking_rule": RANKING_RULE,
        "tables": {
            "main": _table(result.entries, result),
            "per_scenario": _table(per_scenario, result,
                                   _per_scenario(result.entries, names, metric)),
            "robustness": _table(result.robustness_entries, result,
                                 _per_scenario(result.robustness_entries, robust_names, metric)),
            "recovery": _table(result.recovery_entries, result),
            "stress": stress_table(stress) if stress else {"columns": [], "rows": []},
        },
        "curve": result.curve,
        "provenance": provenance,
        "run": {"versions": result.versions, "hardware": result.hardware},
    })


def _scale(lo: float, hi: float, a: float, b: float, log: bool = False):
    if log:
        lo, hi = math.log10(lo), math.log10(hi)
    span = (hi - lo) or 1.0

    def f(v: float) -> float:
        x = math.log10(v) if log else v
        return a + (x - lo) / span * (b - a)
    return f


def _svg_frame(width: int, height: int, title: str, body: list[str], legend: list[tuple[str, str]],
               xlabel: str, ylabel: str) -> str:
    rows = [f'<text x="{width - 200}" y="{30 + 16 * i}" font-size="11" fill="{c}">&#9632; '
            f'{html.escape(n)}</text>' for i, (n, c) in enumerate(legend)]
    return (f'<svg xmlns="http://www.w3.org/2000/svg" class="chart" viewBox="0 0 {width} {height}" '
            f'role="img" aria-label="{html.escape(title)}"><title>{html.escape(title)}</title>'
            f'<text x="{(width - 210) / 2 + 30:.0f}" y="{height - 6}" font-size="12" '
            f'text-anchor="middle">{html.escape(xlabel)}</text>'
            f'<text x="14" y="{height / 2:.0f}" font-size="12" text-anchor="middle" '
            f'transform="rotate(-90 14 {height / 2:.0f})">{html.escape(ylabel)}</text>'
            + "".join(body) + "".join(rows) + "</svg>")


def _ticks(lo: float, hi: float, log: bool) -> list[float]:
    if not hi > lo:  # one value on the axis (a one-sample trace, a single frequency)
        return [lo]
    if log:
        out = [10.0 ** k * m for k in range(math.floor(math.log10(lo)), math.ceil(math.log10(hi)) + 1)
               for m in (1, 2, 5)]
        return [t for t in out if lo <= t <= hi]
    step = 10 ** math.floor(math.log10((hi - lo) or 1.0))
    while (hi - lo) / step > 8:
        step *= 2
    while (hi - lo) / step < 4:
        step /= 2
    return [round(k * step, 10) for k in range(math.ceil(lo / step), math.floor(hi / step) + 1)]


def _chart(series: Sequence[tuple[str, Sequence[float], Sequence[float | None]]], *, title: str,
           xlabel: str, ylabel: str, log: bool, width: int = 640, height: int = 280) -> str:
    """A line chart of ``(name, x, y)`` series (None values skipped) as an SVG string."""
    pts = [(x, y) for _, xs, ys in series for x, y in zip(xs, ys)
           if y is not None and math.isfinite(y) and (not log or (x > 0 and y > 0))]
    if not pts:
        return "<p>(no data)</p>"
    x0, x1 = min(p[0] for p in pts), max(p[0] for p in pts)
    y0, y1 = min(p[1] for p in pts), max(p[1] for p in pts)
    if not log:
        pad = 0.05 * ((y1 - y0) or 1.0)
        y0, y1 = y0 - pad, y1 + pad
    left, right, top, bottom = 60, width - 210, 14, height - 40
    fx, fy = _scale(x0, x1, left, right, log), _scale(y0, y1, bottom, top, log)
    body = [f'<rect x="{left}" y="{top}" width="{right - left}" height="{bottom - top}" '
            'fill="none" stroke="#999"/>']
    for t in _ticks(x0, x1, log):
        body.append(f'<line x1="{fx(t):.1f}" x2="{fx(t):.1f}" y1="{top}" y2="{bottom}" '
                    f'stroke="#eee"/><text x="{fx(t):.1f}" y="{bottom + 14}" font-size="10" '
                    f'text-anchor="middle">{t:g}</text>')
    for t in _ticks(y0, y1, log):
        body.append(f'<line x1="{left}" x2="{right}" y1="{fy(t):.1f}" y2="{fy(t):.1f}" '
                    f'stroke="#eee"/><text x="{left - 4}" y="{fy(t) + 3:.1f}" font-size="10" '
                    f'text-anchor="end">{t:g}</text>')
    legend = []
    for i, (name, xs, ys) in enumerate(series):
        color = PALETTE[i % len(PALETTE)]
        legend.append((name, color))
        path = " ".join(f"{fx(x):.1f},{fy(y):.1f}" for x, y in zip(xs, ys)
                        if y is not None and math.isfinite(y) and (not log or (x > 0 and y > 0)))
        body.append(f'<polyline fill="none" stroke="{color}" stroke-width="1.5" points="{path}">'
                    f'<title>{html.escape(name)}</title></polyline>')
    return _svg_frame(width, height, title, body, legend, xlabel, ylabel)


def curve_svg(curve: Mapping[str, Any]) -> str:
    """The rejection curve (peak gap deviation against load frequency, log-log) as SVG."""
    f = curve["frequency_hz"]
    series = [(f"{a} ({c['information']})", f, c["peak_gap_deviation_mm"])
              for a, c in curve["agents"].items()]
    return _chart(series, title="Disturbance-rejection curve", xlabel="load frequency (Hz)",
                  ylabel="peak gap deviation (mm)", log=True)


def trace_svgs(result: LeaderboardResult) -> dict[str, str]:
    """Per paper scenario of the run, the gap of every agent over time as SVG."""
    out = {}
    for name in [s.name for s in result.scenarios if s.name in stored.TRACE_SCENARIOS]:
        series = [(label, e["traces"][name]["time_s"], e["traces"][name]["gap_mm"])
                  for label, e in result.stored.items() if name in e.get("traces", {})]
        if series:
            out[name] = _chart(series, title=f"gap on {name}", xlabel="time (s)",
                               ylabel="gap (mm)", log=False)
    return out


CSS = """
body{font:14px/1.45 system-ui,-apple-system,Segoe UI,Roboto,sans-serif;margin:24px;color:#222;
max-width:1400px}
h1{font-size:22px;margin:0 0 4px}h2{font-size:17px;margin:28px 0 8px;border-bottom:1px solid #ddd}
.note{color:#555;max-width:1100px}.quick{background:#fff3cd;padding:6px 10px;border-radius:4px}
.wrap{overflow-x:auto}table{border-collapse:collapse;font-size:12.5px;white-space:nowrap}
th,td{border-bottom:1px solid #e5e5e5;padding:4px 8px;text-align:right}
th{cursor:pointer;background:#f6f6f6;position:sticky;top:0;user-select:none}
th[aria-sort=ascending]::after{content:" \\25B2"}th[aria-sort=descending]::after{content:" \\25BC"}
td.text,th.text{text-align:left}
.badge{display:inline-block;padding:0 6px;border-radius:9px;font-size:11px;color:#fff}
.tier-none{background:#2e7d32}.tier-estimated{background:#1565c0}.tier-measured{background:#c62828}
.tier-unknown{background:#757575}.verified{background:#6a1b9a;margin-left:4px}
svg.bar{vertical-align:middle;margin-left:6px}svg.chart{width:640px;max-width:100%;height:auto}
.charts{display:flex;flex-wrap:wrap;gap:8px 24px}.charts h3{font-size:14px;margin:4px 0}
code{font-size:12px}.prov td{text-align:left}
"""

JS = """
(function(){
'use strict';
var data=JSON.parse(document.getElementById('leaderboard-data').textContent);
function fmt(v){if(v===null||v===undefined)return 'n/a';if(typeof v==='number'){
 if(!isFinite(v))return 'n/a';var a=Math.abs(v);if(Number.isInteger(v))return String(v);
 if(a<1e-12)return '0';
 return a>=1000?v.toFixed(0):a>=100?v.toFixed(1):a>=1?v.toFixed(2):v.toPrecision(3);}
 return String(v);}
function sortValue(col,v){if(v===null||v===undefined)return null;
 if(col.kind==='ci')return (typeof v.mean==='number')?v.mean:null;
 if(col.kind==='keyed')return (typeof v.sort==='number')?v.sort:null;
 if(col.kind==='bool')return v?1:0;return v;}
function el(tag,cls,text){var e=document.createElement(tag);if(cls)e.className=cls;
 if(text!==undefined)e.textContent=text;return e;}
var SVGNS='http://www.w3.org/2000/svg';
function bar(mean,ci,max,dot){var s=document.createElementNS(SVGNS,'svg');s.setAttribute('class','bar');
 s.setAttribute('width','60');s.setAttribute('height','10');
 if(typeof mean!=='number'||!(max>0))return s;var w=60/max,c=(typeof ci==='number')?ci:0;
 var r=document.createElementNS(SVGNS,'rect');r.setAttribute('x',Math.max(0,(mean-c)*w));
 r.setAttribute('width',Math.max(1,2*c*w));r.setAttribute('y','3');r.setAttribute('height','4');
 r.setAttribute('fill','#90caf9');s.appendChild(r);var d=document.createElementNS(SVGNS,'circle');
 d.setAttribute('cx',Math.min(60,(typeof dot==='number'?dot:mean)*w));
 d.setAttribute('cy','5');d.setAttribute('r','2.5');
 d.setAttribute('fill','#0d47a1');s.appendChild(d);return s;}
function cell(col,row,verified,max){var v=row[col.key],td=el('td',col.kind==='text'?'text':'');
 var sv=sortValue(col,v);td.setAttribute('data-key',col.key);
 td.setAttribute('data-sort',sv===null?'':String(sv));
 if(col.key==='information'){td.appendChild(el('span','badge tier-'+v,String(v)));return td;}
 if(col.kind==='ci'&&v&&typeof v.low==='number'){
  td.appendChild(document.createTextNode(fmt(v.mean)+' ['+fmt(v.low)+', '+fmt(v.high)+']'));
  td.appendChild(bar((v.low+v.high)/2,(v.high-v.low)/2,max,v.mean));return td;}
 if(col.kind==='ci'){td.appendChild(document.createTextNode(fmt(v&&v.mean)+
  ((v&&typeof v.ci95==='number')?' \\u00b1 '+fmt(v.ci95):'')));
  td.appendChild(bar(v&&v.mean,v&&v.ci95,max));return td;}
 if(col.kind==='keyed'){td.textContent=v?String(v.text):'n/a';return td;}
 td.textContent=col.kind==='bool'?(v?'yes':'no'):fmt(v);
 if(col.key==='agent'&&verified){td.appendChild(el('span','badge verified','verified'));}
 return td;}
function render(id,table){var root=document.getElementById(id);if(!root)return;
 var tbl=el('table'),thead=el('thead'),tr=el('tr'),tbody=el('tbody');
 tbl.setAttribute('data-table',id);
 var order=table.rows.map(function(_,i){return i;}),state={key:null,dir:1};
 var maxes={};table.columns.forEach(function(c){if(c.kind!=='ci')return;var m=0;
  table.rows.forEach(function(r){var v=r[c.key];if(v&&typeof v.mean==='number'){
   m=Math.max(m,v.mean+(typeof v.ci95==='number'?v.ci95:0),
    typeof v.high==='number'?v.high:0);}});maxes[c.key]=m;});
 function body(){tbody.textContent='';order.forEach(function(i){var r=el('tr');
  r.setAttribute('data-index',String(i));table.columns.forEach(function(c){
   r.appendChild(cell(c,table.rows[i],table.verified[i],maxes[c.key]));});tbody.appendChild(r);});}
 table.columns.forEach(function(c){var th=el('th',c.kind==='text'?'text':'',c.head);
  th.setAttribute('data-key',c.key);th.title='sort by '+c.head;
  th.addEventListener('click',function(){state.dir=(state.key===c.key)?-state.dir:1;
   state.key=c.key;order.sort(function(a,b){var x=sortValue(c,table.rows[a][c.key]),
    y=sortValue(c,table.rows[b][c.key]);if(x===null&&y===null)return a-b;
    if(x===null)return 1;if(y===null)return -1;
    var d=(typeof x==='number'&&typeof y==='number')?x-y:String(x).localeCompare(String(y));
    return d===0?a-b:state.dir*d;});
   Array.prototype.forEach.call(thead.querySelectorAll('th'),function(h){h.removeAttribute('aria-sort');});
   th.setAttribute('aria-sort',state.dir>0?'ascending':'descending');body();});
  tr.appendChild(th);});
 thead.appendChild(tr);tbl.appendChild(thead);tbl.appendChild(tbody);body();
 var wrap=el('div','wrap');wrap.appendChild(tbl);root.appendChild(wrap);}
render('main',data.tables.main);render('per_scenario',data.tables.per_scenario);
render('robustness',data.tables.robustness);render('recovery',data.tables.recovery);
render('stress',data.tables.stress);
var prov=document.getElementById('provenance');
if(prov){var t=el('table','prov'),h=el('tr');
 ['agent','status','tier','spec','agent hash','created','commit','env version','hardware','seeds']
 .forEach(function(k){h.appendChild(el('th','text',k));});t.appendChild(h);
 data.provenance.forEach(function(p){var r=el('tr');
  var a=el('td','text',p.agent);if(p.verified)a.appendChild(el('span','badge verified','verified'));
  r.appendChild(a);r.appendChild(el('td','text',p.status));
  var tier=el('td','text');tier.appendChild(el('span','badge tier-'+p.information,p.information));
  r.appendChild(tier);r.appendChild(el('td','text',p.spec+' ('+p.kind+')'));
  r.appendChild(el('td','text',p.agent_hash.slice(0,19)));r.appendChild(el('td','text',p.created));
  r.appendChild(el('td','text',p.commit?p.commit.slice(0,10):'n/a'));
  r.appendChild(el('td','text','maglev-gym '+p.env_version.maglev_gym+', env '+p.env_version.env));
  r.appendChild(el('td','text',(p.hardware.cpu||'?')+' ('+p.hardware.cores+' cores)'));
  r.appendChild(el('td','text',p.seeds.join(',')));t.appendChild(r);});
 var w=el('div','wrap');w.appendChild(t);prov.appendChild(w);}
document.body.setAttribute('data-ready','1');
})();
"""


def page_html(result: LeaderboardResult, stress: Mapping[str, Any] | None = None) -> str:
    """``index.html``: the self-contained leaderboard page of ``result`` (and the breaking points
    of a ``stress`` report)."""
    data = page_data(result, stress)
    blob = json.dumps(data, ensure_ascii=False, allow_nan=False).replace("</", "<\\/")
    s = data["suite"]
    esc = html.escape
    parts = [
        "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
        "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
        f"<title>{esc(data['title'])}</title><link rel=\"icon\" href=\"data:,\">"
        f"<style>{CSS}</style></head><body>",
        f"<h1>{esc(data['title'])}</h1>",
        f"<p class=\"note\">Suite: {esc(', '.join(s['scenarios']))}; seeds {esc(str(s['seeds']))}; "
        f"{s['steps']} steps per episode. Generated by <code>maglev-bench leaderboard</code> from "
        "the stored entries (<code>entries/</code>), never edited by hand. Click a column head to "
        "sort. Values: mean over seeds &plusmn; 95 % CI half-width (the bar: the interval, the dot: "
        "the mean). Tiers: <span class=\"badge tier-none\">none</span> "
        "<span class=\"badge tier-estimated\">estimated</span> "
        "<span class=\"badge tier-measured\">measured</span> (privileged); "
        "<span class=\"badge verified\">verified</span>: an outside entry checked by "
        "<code>maglev-bench verify</code>.</p>",
    ]
    if data["quick"]:
        parts.append("<p class=\"quick\">Quick run: not the full suite (fewer seeds, scenarios "
                     "or steps).</p>")
    parts += ["<h2>Main table</h2><div id=\"main\"></div>",
              f"<p class=\"note\">{esc(data['ranking_rule'])}</p>",
              f"<h2>{esc(s['score_metric'])} per scenario</h2><div id=\"per_scenario\"></div>"]
    if data["tables"]["robustness"]["rows"]:
        parts.append("<h2>Robustness (beyond the paper)</h2>"
                     f"<p class=\"note\">Scenarios: {esc(', '.join(s['robustness']))}; ranked by "
                     "the same rule, separately.</p><div id=\"robustness\"></div>")
    if data["tables"]["recovery"]["rows"]:
        parts.append("<h2>Recovery from a start offset (not ranked)</h2>"
                     f"<p class=\"note\">Scenarios: {esc(', '.join(s.name for s in result.recovery))}"
                     "; no load change, the start gap drawn per seed.</p><div id=\"recovery\"></div>")
    if data["tables"]["stress"]["rows"]:
        st = data["tables"]["stress"]
        parts.append("<h2>Stress curves: breaking points</h2><p class=\"note\">From "
                     f"<code>maglev-bench stress</code> (seeds {esc(str(st['seeds']))}): per axis "
                     "the smallest severity at which any seed fails, and in brackets the margin "
                     "(breaking point / the robustness suite's setting); <code>&gt;</code>: held "
                     "over the whole range. Curves: <code>results/stress/stress_&lt;axis&gt;.png"
                     "</code>.</p><div id=\"stress\"></div>")
    if result.curve is not None:
        parts.append("<h2>Disturbance-rejection curve</h2>" + curve_svg(result.curve))
    traces = trace_svgs(result)
    if traces:
        parts.append("<h2>Gap traces on the paper scenarios</h2><p class=\"note\">Seed "
                     f"{result.seeds[0]}, every {stored.TRACE_EVERY_S * 1e3:g} ms.</p><div class=\"charts\">"
                     + "".join(f"<div><h3>{esc(n)}</h3>{svg}</div>" for n, svg in traces.items())
                     + "</div>")
    run = data["run"]
    pkgs = ", ".join(f"{k} {v}" for k, v in run["versions"].items() if v != "not installed")
    parts += ["<h2>Provenance</h2>",
              f"<p class=\"note\">This run: {esc(pkgs)}; {esc(str(run['hardware'].get('cpu')))} "
              f"({run['hardware'].get('cores')} cores). Suite hash <code>{esc(str(s['hash']))}</code>; "
              "scenario hashes: " + ", ".join(f"{esc(k)} <code>{esc(v[7:19])}</code>"
                                              for k, v in s["scenario_hashes"].items()) + ".</p>",
              "<div id=\"provenance\"></div>",
              f"<script id=\"leaderboard-data\" type=\"application/json\">{blob}</script>",
              f"<script>{JS}</script></body></html>\n"]
    return "".join(parts)


def find_chromium() -> str | None:
    """The first of ``CHROMIUM`` on the PATH, or None."""
    for name in CHROMIUM:
        path = shutil.which(name)
        if path:
            return path
    return None


def screenshot(page: str, width: int = 1400, height: int = 2400, timeout_s: float = 120.0) -> bytes:
    """A PNG of ``page`` (HTML text) rendered by a headless Chromium (``UserInputError`` if none
    is installed: ``apt-get install chromium``)."""
    browser = find_chromium()
    if browser is None:
        raise UserInputError("--screenshot needs Chromium (none of "
                             f"{list(CHROMIUM)} is on the PATH; e.g. apt-get install chromium)")
    with tempfile.TemporaryDirectory(prefix="maglev-page-") as tmp:
        html_file, png = Path(tmp, "index.html"), Path(tmp, "screenshot.png")
        html_file.write_text(page)
        cmd = [browser, *CHROMIUM_FLAGS, f"--user-data-dir={Path(tmp, 'profile')}",
               f"--window-size={width},{height}", f"--screenshot={png}",
               "--virtual-time-budget=5000", html_file.as_uri()]
        try:
            subprocess.run(cmd, capture_output=True, timeout=timeout_s, check=False)
        except subprocess.TimeoutExpired:
            raise UserInputError(f"{browser} took over {timeout_s:g} s for the screenshot") from None
        if not png.is_file() or png.stat().st_size == 0:
            raise UserInputError(f"{browser} wrote no screenshot")
        return png.read_bytes()
