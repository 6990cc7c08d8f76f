"""Self-contained HTML reports of a run: what the paper shows in Figs 4–12 and Table 2, for any
log, in one file that opens offline.

`build_report(source, out, ...)` renders a `trackan.pipeline.Analysis`, or runs the pipeline on a
FieldRun, a log path, or a batch output folder of one file (``run.parquet`` with
``params.toml`` and ``sweep.parquet`` beside it) first. The first screen answers "how did my
run go"; the report holds, in this order:

* the plant used (identified or nominal, as the Analysis says) and the gains of each replayed
  controller, with their source; the logged run's own metrics (controller ``logged``);
* the logged run: ω with ω_ref, the tracking error and the voltage of each side; the path
  (x, y), with the reference path when given;
* per side, one figure of linked panels (zoom one, all follow; every time-axis figure follows
  the others): the replays' ω, error and voltage with the logged trace on top, and AITSM's
  adaptive λ̂, D̂0, D̂1. The ω, e and u axes are drawn to the logged range (+ 25 %): a replay
  that leaves it (a saturating one at ±24 V) is named in the legend and in a note with its
  full range, and hidden until its legend entry is clicked, instead of covering the log;
* the Table 2 comparison (side, criterion, unit; MAXE, RMSE, improvement %) with the
  chattering indices and verdicts (every column with its unit), and the spectrum (Welch) of u;
* identification with intervals and the simulated-vs-logged speed; soil values when present;
* for a sweep, the objective vs chattering scatter (axes name the metric and unit) with its
  Pareto front and the best set (ties flagged), and a parallel-coordinates view of the swept
  gain sets (reference rows such as Table 1 listed apart, so they do not squeeze the axes);
* the run details and the import report (sources, rates, gaps, derived signals, warnings).

Every table has a caption and a header row.

Self-contained and offline: plotly.js and the figure data are embedded, gzip-compressed and
base64-encoded, and unpacked in the page with the browser's own ``DecompressionStream``; the
page makes no request. Every text that comes from a log (topic names, metadata, warnings) is
cleaned (`trackan._text.clean`: control characters escaped, long texts cut with their length)
and HTML-escaped, in the page and in the figures; the import report shows at most
`MAX_LISTED` sources and items per list. Long runs are reduced for display only (minimum
and maximum per bucket, so spikes stay visible), never for the metrics.
"""

from __future__ import annotations

import base64
import gzip
import html
import itertools
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from trackan._text import clean
from trackan.errors import ConfigError, TrackanError
from trackan.run import SIDES, FieldRun

__all__ = ["DISPLAY_POINTS", "METRIC_LABELS", "build_index", "build_report", "minmax_downsample",
           "render_reports"]

DISPLAY_POINTS = 3000  # per trace, after min/max bucketing
_COLORS = {"logged": "#444444", "aitsm": "#d62728", "smc": "#1f77b4", "pid": "#2ca02c",
           "ref": "#ff7f0e"}


def minmax_downsample(t: np.ndarray, y: np.ndarray, points: int = DISPLAY_POINTS
                      ) -> tuple[np.ndarray, np.ndarray]:
    """At most ``points`` samples: the minimum and maximum of each of ``points/2`` buckets, in
    time order (NaNs are kept as gaps). Shorter series come back unchanged."""
    n = t.size
    if n <= points:
        return t, y
    buckets = max(points // 2, 1)
    edges = np.linspace(0, n, buckets + 1).astype(int)
    out_i: list[int] = []
    for a, b in itertools.pairwise(edges):
        seg = y[a:b]
        if not np.isfinite(seg).any():
            out_i.append(a)
            continue
        i0, i1 = a + int(np.nanargmin(seg)), a + int(np.nanargmax(seg))
        out_i += sorted({i0, i1})
    idx = np.array(out_i)
    return t[idx], y[idx]


def _esc(text: Any) -> str:
    """Text for the page: cleaned (control characters escaped, long texts cut), then
    HTML-escaped."""
    return html.escape(clean(text), quote=True)


def _num(v: Any, fmt: str = ".4g") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    if isinstance(v, bool | np.bool_):
        return "yes" if v else "no"
    if isinstance(v, (int, float, np.floating, np.integer)):
        return format(float(v), fmt)
    return _esc(v)


#: Column headers of metric columns: the metric and its unit (trackan.metrics).
METRIC_LABELS = {"rmse": "RMSE [rad/s]", "maxe": "MAXE [rad/s]", "iae": "IAE [rad]",
                 "energy": "energy ∫u²dt [V²·s]", "tv_rate": "tv_rate [V/s]",
                 "hf_share": "hf_share [–]", "reversal_rate": "reversal_rate [1/s]",
                 "saturated_share": "saturated_share [–]",
                 "projection_share": "projection_share [–]", "diverged_at": "diverged at [s]"}
_METRIC_UNITS = {"rmse": "rad/s", "maxe": "rad/s", "iae": "rad", "energy": "V²·s",
                 "tv_rate": "V/s", "hf_share": "–", "reversal_rate": "1/s",
                 "saturated_share": "–", "projection_share": "–"}


def _table(df: pd.DataFrame, cls: str = "", caption: str | None = None,
           labels: Mapping[str, str] | None = None) -> str:
    """An HTML table with a header row (column names through ``labels``, else
    `METRIC_LABELS`) and, when given, a caption."""
    lab = {**METRIC_LABELS, **(labels or {})}
    head = "".join(f"<th>{_esc(lab.get(str(c), c))}</th>" for c in df.columns)
    rows = "".join("<tr>" + "".join(f"<td>{_num(v)}</td>" for v in r) + "</tr>"
                   for r in df.itertuples(index=False))
    cap = f"<caption>{_esc(caption)}</caption>" if caption else ""
    return (f'<table class="{cls}">{cap}<thead><tr>{head}</tr></thead><tbody>{rows}</tbody>'
            "</table>")


def _kv(rows: Sequence[tuple[str, Any]], caption: str | None = None,
        header: tuple[str, str] = ("item", "value")) -> str:
    """A two-column table of labelled values, with a header row."""
    cap = f"<caption>{_esc(caption)}</caption>" if caption else ""
    body = "".join(f"<tr><th>{_esc(k)}</th><td>{_esc(v)}</td></tr>" for k, v in rows)
    return (f'<table class="kv">{cap}<thead><tr><th>{_esc(header[0])}</th>'
            f"<th>{_esc(header[1])}</th></tr></thead><tbody>{body}</tbody></table>")


def _trace(x: np.ndarray, y: np.ndarray, name: str, color: str, *, dash: str | None = None,
           axis: int = 1, legend: bool = True, group: str | None = None, width: float = 1.2,
           opacity: float = 1.0) -> dict[str, Any]:
    tx, ty = minmax_downsample(np.asarray(x, np.float64), np.asarray(y, np.float64))
    ty = np.where(np.isfinite(ty), ty, np.nan)
    return {"type": "scattergl" if tx.size > 2000 else "scatter", "mode": "lines",
            "x": np.round(tx, 4).tolist(),
            "y": [None if not math.isfinite(v) else float(f"{v:.5g}") for v in ty],
            "name": _esc(name), "opacity": opacity,
            "line": {"color": color, "width": width, **({"dash": dash} if dash else {})},
            "xaxis": "x" if axis == 1 else f"x{axis}", "yaxis": "y" if axis == 1 else f"y{axis}",
            "showlegend": legend, "legendgroup": group or _esc(name)}


def _stack_layout(titles: Sequence[str], height_each: int = 180) -> dict[str, Any]:
    """Vertically stacked panels sharing one time axis (linked zoom inside the figure)."""
    n = len(titles)
    gap = 0.04
    h = (1 - gap * (n - 1)) / n
    lay: dict[str, Any] = {"height": height_each * n + 80, "margin": {"l": 60, "r": 20,
                                                                       "t": 30, "b": 40},
                           "hovermode": "x unified", "legend": {"orientation": "h", "y": 1.02,
                                                                "x": 0, "yanchor": "bottom"}}
    for i, title in enumerate(titles):
        k = "" if i == 0 else str(i + 1)
        top = 1 - i * (h + gap)
        lay[f"yaxis{k}"] = {"domain": [top - h, top], "title": {"text": _esc(title)},
                            "anchor": f"x{k}"}
        lay[f"xaxis{k}"] = {"anchor": f"y{k}", "matches": "x" if i else None,
                            "showticklabels": i == n - 1,
                            **({"title": {"text": "t [s]"}} if i == n - 1 else {})}
        if i == 0:
            lay["xaxis"].pop("matches")
    return lay


class _Report:
    def __init__(self, title: str) -> None:
        self.title = title
        self.sections: list[str] = []
        self.figs: list[tuple[str, dict[str, Any]]] = []

    def h(self, text: str) -> None:
        self.sections.append(f"<h2>{_esc(text)}</h2>")

    def p(self, text: str) -> None:
        self.sections.append(f"<p>{_esc(text)}</p>")

    def raw(self, markup: str) -> None:
        self.sections.append(markup)

    def fig(self, data: list[dict[str, Any]], layout: dict[str, Any], linked: bool = False,
            fid: str | None = None) -> None:
        fid = fid or f"fig{len(self.figs)}"
        self.figs.append((fid, {"data": data, "layout": layout, "linked": linked}))
        self.sections.append(f'<div class="fig" id="{fid}"></div>')

    def render(self) -> str:
        import plotly

        js_path = Path(plotly.__file__).parent / "package_data" / "plotly.min.js"
        lib = base64.b64encode(gzip.compress(js_path.read_bytes(), 9)).decode()
        figs = base64.b64encode(gzip.compress(json.dumps(
            {fid: f for fid, f in self.figs}, separators=(",", ":"), allow_nan=False
        ).encode(), 9)).decode()
        body = "\n".join(self.sections)
        return _PAGE.format(title=_esc(self.title), body=body, lib=lib, figs=figs,
                            version=_esc(plotly.__version__))


_PAGE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta http-equiv="Content-Security-Policy"
 content="default-src 'none'; script-src 'unsafe-inline' 'unsafe-eval';
 style-src 'unsafe-inline'; img-src data: blob:; worker-src blob:">
<title>{title}</title>
<style>
body {{ font-family: system-ui, sans-serif; margin: 1.5em auto; max-width: 1200px; color: #222; }}
table {{ border-collapse: collapse; margin: 0.5em 0 1em; font-size: 0.9em; }}
th, td {{ border: 1px solid #ccc; padding: 2px 8px; text-align: right; }}
th {{ background: #f3f3f3; }} td:first-child, th:first-child {{ text-align: left; }}
table.kv td, table.kv th {{ text-align: left; }}
caption {{ caption-side: top; text-align: left; font-weight: 600; padding: 2px 0; }}
.fig {{ width: 100%; min-height: 200px; }} .warn {{ color: #a33; }} code {{ font-size: 0.9em; }}
#status {{ color: #777; font-size: 0.85em; }}
</style></head><body>
<h1>{title}</h1>
<p id="status">plots load from this file (plotly.js {version} embedded); no network is used.</p>
{body}
<script id="plotly-lib" type="application/octet-stream">{lib}</script>
<script id="figures" type="application/octet-stream">{figs}</script>
<script>
(async function () {{
  const status = document.getElementById("status");
  async function unpack(id) {{
    const b64 = document.getElementById(id).textContent;
    const bin = Uint8Array.from(atob(b64), c => c.charCodeAt(0));
    const stream = new Blob([bin]).stream().pipeThrough(new DecompressionStream("gzip"));
    return await new Response(stream).text();
  }}
  if (typeof DecompressionStream === "undefined") {{
    status.textContent = "this browser cannot unpack the embedded plots " +
      "(no DecompressionStream); the tables are complete";
    return;
  }}
  (0, eval)(await unpack("plotly-lib"));
  const figs = JSON.parse(await unpack("figures"));
  const linked = [];
  for (const [id, f] of Object.entries(figs)) {{
    await Plotly.newPlot(id, f.data, f.layout, {{responsive: true, displaylogo: false}});
    if (f.linked) linked.push(document.getElementById(id));
  }}
  let syncing = false;
  for (const el of linked) {{
    el.on("plotly_relayout", ev => {{
      if (syncing) return;
      // any panel's time axis (they all match xaxis): a drag zoom, a set range or a reset
      const upd = {{}};
      for (const k of Object.keys(ev)) {{
        const m = /^(xaxis\\d*)\\.(range\\[0\\]|range|autorange)$/.exec(k);
        if (!m) continue;
        if (m[2] === "range[0]") upd["xaxis.range"] = [ev[k], ev[m[1] + ".range[1]"]];
        else if (m[2] === "range") upd["xaxis.range"] = ev[k];
        else upd["xaxis.autorange"] = true;
        break;
      }}
      if (!Object.keys(upd).length) return;
      syncing = true;
      Promise.all(linked.filter(o => o !== el).map(o => Plotly.relayout(o, upd)))
        .finally(() => {{ syncing = false; }});
    }});
  }}
  status.textContent = "plots: " + Object.keys(figs).length +
    " (zoom a time axis: the side figures follow each other)";
  document.body.dataset.ready = "1";
}})().catch(err => {{
  document.getElementById("status").textContent = "plots failed: " + err;
  throw err;
}});
</script></body></html>
"""


# -- sections -----------------------------------------------------------------------------------


def _summary(rep: _Report, run: FieldRun) -> None:
    m = run.meta
    rows = [("source", m.source), ("format", m.format), ("samples", len(run.data)),
            ("duration [s]", f"{run.duration:.3f}"), ("control period dt [s]", f"{run.dt:g}"),
            ("start", m.start_time.isoformat() if m.start_time else "–"),
            ("vehicle", f"r_s = {m.vehicle.sprocket_radius:g} m, B = {m.vehicle.track_gauge:g}"
                        f" m, L = {m.vehicle.track_length:g} m, b = {m.vehicle.track_width:g} m"),
            ("signals", ", ".join(run.data.columns))]
    rep.h("Run details")
    rep.raw(_kv(rows, "the run as read"))
    ir = m.import_report
    if ir is None:
        return
    rep.h("Import report")
    if ir.sources:
        df = pd.DataFrame([{"source": s.name, "type": s.type, "seen": s.seen,
                            "decoded": s.decoded, "failed": s.failed, "first [s]": s.first_t,
                            "last [s]": s.last_t, "rate [Hz]": s.rate_hz}
                           for s in ir.sources[:MAX_LISTED]])
        rep.raw(_table(df, caption="sources of the log: messages seen and decoded")
                + _more(len(ir.sources), "sources"))
    for label, items, cls in (("derived", ir.derived, ""), ("gaps", ir.gaps, "warn"),
                              ("missing", ir.missing, "warn"), ("warnings", ir.warnings, "warn")):
        if items:
            lis = "".join(f"<li>{_esc(x)}</li>" for x in items[:MAX_LISTED])
            rep.raw(f'<p class="{cls}"><b>{label}</b></p><ul class="{cls}">{lis}</ul>'
                    + _more(len(items), label))
    if m.signal_map:
        rep.raw("<details><summary>signal map</summary><ul>" + "".join(
            f"<li><code>{_esc(k)}</code>: {_esc(v)}</li>" for k, v in m.signal_map[:MAX_LISTED])
                + "</ul>" + _more(len(m.signal_map), "signal map entries") + "</details>")


#: Sources, warnings, gaps … of the import report shown at most (each list).
MAX_LISTED = 200


def _more(n: int, what: str) -> str:
    """The line under a list cut at `MAX_LISTED`."""
    if n <= MAX_LISTED:
        return ""
    return (f'<p class="warn">… and {n - MAX_LISTED:,} more {_esc(what)} ({n:,} in all; '
            "the run's import report holds every one)</p>")


def _path(rep: _Report, run: FieldRun, ref: np.ndarray | None) -> None:
    if not {"x", "y"} <= set(run.data.columns):
        return
    rep.h("Path (paper Figs 4, 9)")
    x, y = run.data["x"].to_numpy(), run.data["y"].to_numpy()
    step = max(1, x.size // DISPLAY_POINTS)
    data = [{"type": "scatter", "mode": "lines", "x": np.round(x[::step], 3).tolist(),
             "y": np.round(y[::step], 3).tolist(), "name": "logged",
             "line": {"color": _COLORS["logged"]}}]
    if ref is not None:
        data.append({"type": "scatter", "mode": "lines", "x": ref[:, 0].tolist(),
                     "y": ref[:, 1].tolist(), "name": "reference path",
                     "line": {"color": _COLORS["ref"], "dash": "dash"}})
    rep.fig(data, {"height": 450, "xaxis": {"title": {"text": "x [m]"}},
                   "yaxis": {"title": {"text": "y [m]"}, "scaleanchor": "x"},
                   "margin": {"l": 60, "r": 20, "t": 20, "b": 40}})


_PLANT_SOURCES = {"identified": "identified from this log",
                  "nominal": "nominal TR400 drive (the log does not determine m and n)",
                  "given": "given by the caller (--plant / --params)"}


def _gains_label(an: Any, controller: str, gains: Any) -> str:
    """Where a controller's gains came from: the Analysis' own label when it has one, else
    the defaults (the paper's Table 1 for AITSM and SMC) or given."""
    src = getattr(an, "gains_source", None)
    if isinstance(src, Mapping) and controller in src:
        return str(src[controller])
    if isinstance(src, str):
        return src
    try:
        default = type(gains)() == gains
    except TypeError:
        default = False
    if default:
        return "defaults (paper Table 1)" if controller in ("aitsm", "smc") else "defaults"
    return "given"


def _gains_text(gains: Any) -> str:
    d = gains.to_dict() if hasattr(gains, "to_dict") else dict(gains)
    return ", ".join(f"{k} = {v:g}" if isinstance(v, int | float) and not isinstance(v, bool)
                     else f"{k} = {v}" for k, v in d.items())


def _logged_rows(res: Any) -> pd.DataFrame | None:
    if res is None or "logged" not in set(res.metrics.index.get_level_values("controller")):
        return None
    rows: pd.DataFrame = res.metrics.xs("logged", level="controller").reset_index()
    return rows


def _overview(rep: _Report, an: Any) -> None:
    """The first screen: what was run on which plant with which gains, and the log's own
    metrics."""
    run, res = an.run, an.result
    rep.h("How the run went")
    rows: list[tuple[str, Any]] = [
        ("log", run.meta.source),
        ("duration [s], samples, control rate [Hz]",
         f"{run.duration:.3f}, {len(run.data):,}, {1.0 / run.dt:g}")]
    src = _PLANT_SOURCES.get(an.plant_source, an.plant_source)
    model = getattr(an, "plant_model", "one-track")
    fast = getattr(an, "fast_fit", None)
    cp = getattr(an, "coupled_plant", None)
    if model == "coupled" and cp is not None:
        rows.append(("plant model", f"coupled: both drives, thrust on slip, the body; dead "
                                    f"time {cp.lag * 1e3:.2f} ms"))
    elif fast is not None:
        rows.append(("plant model", "one-track (no coupled plant: the notes say why): each "
                                    "drive with the inertia and dead time its controller "
                                    "meets, from the log's command changes (" + ", ".join(
                                        f"{s} {st}" for s, st in fast.status.items()) + ")"))
    else:
        rows.append(("plant model", "one-track: each drive alone under the logged load"))
    for s, p in an.plant.items():
        lag = f", dead time {p.lag * 1e3:.2f} ms" if p.lag else ""
        rows.append((f"plant, {s} side", f"m = {p.m:.5g} V·s²/rad, n = {p.n:.5g} V·s/rad"
                                         f"{lag} ({src})"))
    if res is not None:
        for c, g in res.gains.items():
            rows.append((f"gains, {c}: {_gains_label(an, c, g)}", _gains_text(g)))
        rows.append(("replay", f"{res.rate_hz:g} Hz, u limit ±{res.u_max:g} V, load "
                               f"{res.disturbance}"))
    rep.raw(_kv(rows, "plant and gains used by this report"))
    logged = _logged_rows(res)
    if logged is None:
        why = ("no replay ran" if res is None else "the run has no logged ω and u per side")
        rep.p(f"no metrics of the logged run: {why}")
        return
    cols = ["side", "rmse", "maxe", "iae", "tv_rate", "hf_share", "reversal_rate",
            "saturated_share", "verdict"]
    rep.raw(_table(logged[[c for c in cols if c in logged.columns]],
                   caption="the logged run (controller: logged): tracking and chattering per "
                           "side"))


def _axis_range(*arrays: np.ndarray) -> tuple[float, float] | None:
    """The finite range of ``arrays`` with a margin of 25 % of its span (at least 5 % of its
    size): the y range of a panel drawn to the logged data."""
    vals = [a[np.isfinite(a)] for a in arrays if a is not None]
    vals = [v for v in vals if v.size]
    if not vals:
        return None
    lo = float(min(v.min() for v in vals))
    hi = float(max(v.max() for v in vals))
    pad = max(0.25 * (hi - lo), 0.05 * max(abs(lo), abs(hi)), 1e-3)
    return lo - pad, hi + pad


_LOGGED_SIDE_COLORS = {"left": "#444444", "right": "#8c564b"}


def _logged(rep: _Report, run: FieldRun) -> None:
    """The logged ω with ω_ref, the error and u of each side, in one linked figure."""
    cols = run.data.columns
    sides = [s for s in SIDES if f"{s}.omega" in cols]
    if not sides:
        rep.p("the run has no logged ω to draw")
        return
    t = run.t
    titles = [f"ω {s} [rad/s]" for s in sides]
    has_e = any(f"{s}.omega_ref" in cols for s in sides)
    has_u = any(f"{s}.u" in cols for s in sides)
    if has_e:
        titles.append("e = ω − ω_ref [rad/s]")
    if has_u:
        titles.append("u [V]")
    data: list[dict[str, Any]] = []
    for i, s in enumerate(sides):
        w = run.data[f"{s}.omega"].to_numpy()
        col = _LOGGED_SIDE_COLORS[s]
        if f"{s}.omega_ref" in cols:
            ref = run.data[f"{s}.omega_ref"].to_numpy()
            data.append(_trace(t, ref, f"ω_ref {s}", _COLORS["ref"], dash="dash", axis=i + 1))
            data.append(_trace(t, w - ref, f"e {s}", col, axis=len(sides) + 1,
                               group=f"logged {s}", legend=False))
        data.append(_trace(t, w, f"logged {s}", col, axis=i + 1, group=f"logged {s}"))
        if f"{s}.u" in cols:
            data.append(_trace(t, run.data[f"{s}.u"].to_numpy(), f"u {s}", col,
                               axis=len(titles), group=f"logged {s}", legend=False))
    lay = _stack_layout(titles, 150)
    panels: list[list[np.ndarray]] = [
        [run.data[c].to_numpy() for c in (f"{s}.omega", f"{s}.omega_ref") if c in cols]
        for s in sides]
    if has_e:
        panels.append([run.data[f"{s}.omega"].to_numpy() - run.data[f"{s}.omega_ref"].to_numpy()
                       for s in sides if f"{s}.omega_ref" in cols])
    if has_u:
        panels.append([run.data[f"{s}.u"].to_numpy() for s in sides if f"{s}.u" in cols])
    for i, arrays in enumerate(panels):
        r = _axis_range(*arrays)
        if r is not None:
            lay["yaxis" if i == 0 else f"yaxis{i + 1}"]["range"] = [round(r[0], 6),
                                                                    round(r[1], 6)]
    rep.h("Logged run: speed, error and voltage per side")
    rep.fig(data, lay, linked=True, fid="fig-logged")


def _replay_side(rep: _Report, run: FieldRun, res: Any, s: str) -> None:
    """One side's replays with the logged trace on top; the ω, e and u panels are drawn to the
    logged range, and a replay that leaves it is named in the legend and in a note."""
    cols = run.data.columns
    t = run.t
    w = run.data[f"{s}.omega"].to_numpy()
    ref = run.data[f"{s}.omega_ref"].to_numpy() if f"{s}.omega_ref" in cols else None
    u = run.data[f"{s}.u"].to_numpy() if f"{s}.u" in cols else None
    ranges = {1: _axis_range(w, *(() if ref is None else (ref,))),
              2: None if ref is None else _axis_range(w - ref),
              3: None if u is None else _axis_range(u)}
    units = {1: ("ω", "rad/s"), 2: ("e", "rad/s"), 3: ("u", "V")}
    titles = ["ω [rad/s]", "e = ω − ω_ref [rad/s]", "u [V]"]
    has_aitsm = ("aitsm", s) in res.traces
    if has_aitsm:
        titles += ["λ̂ (AITSM)", "D̂0, D̂1 (AITSM)"]
    data: list[dict[str, Any]] = []
    off_notes: list[str] = []
    # replayed controllers first, the log on top: later traces are drawn over earlier ones
    for c in dict.fromkeys(k[0] for k in res.traces):
        if (c, s) not in res.traces:
            continue
        tr = res.trace(c, s)
        tt = tr.index.to_numpy()
        series = {1: tr["omega"].to_numpy(), 2: tr["e"].to_numpy(), 3: tr["u"].to_numpy()}
        off = []
        for ax, y in series.items():
            r, fin = ranges[ax], y[np.isfinite(y)]
            if r is not None and fin.size and (fin.min() < r[0] or fin.max() > r[1]):
                name, unit = units[ax]
                off.append(name)
                off_notes.append(f"{c} {name} {fin.min():.4g} … {fin.max():.4g} {unit}")
        col = _COLORS.get(c, "#9467bd")
        group = f"replayed {c}"
        name = group + (f" (off the plot: {', '.join(off)}; click to show)" if off else "")
        kw: dict[str, Any] = {"group": group, "opacity": 0.75}
        hidden = len(data)
        data.append(_trace(tt, series[1], name, col, **kw))
        data.append(_trace(tt, series[2], name, col, axis=2, legend=False, **kw))
        data.append(_trace(tt, series[3], name, col, axis=3, legend=False, **kw))
        if c == "aitsm":
            data.append(_trace(tt, tr["lambda_hat"].to_numpy(), "λ̂", col, axis=4,
                               legend=False, **kw))
            data.append(_trace(tt, tr["d0_hat"].to_numpy(), "D̂0", col, axis=5, legend=False,
                               **kw))
            data.append(_trace(tt, tr["d1_hat"].to_numpy(), "D̂1", "#8c564b", axis=5,
                               legend=False, dash="dot", **kw))
        if off:  # marked and hidden until asked for: it would cover the log
            for d in data[hidden:]:
                d["visible"] = "legendonly"
    lw: dict[str, Any] = {"width": 1.8, "group": "logged"}
    if ref is not None:
        data.append(_trace(t, w - ref, "logged", _COLORS["logged"], axis=2, legend=False, **lw))
    data.append(_trace(t, w, "logged", _COLORS["logged"], **lw))
    if ref is not None:
        data.append(_trace(t, ref, "ω_ref", _COLORS["ref"], dash="dash"))
    if u is not None:
        data.append(_trace(t, u, "logged", _COLORS["logged"], axis=3, legend=False, **lw))
    lay = _stack_layout(titles)
    for ax, r in ranges.items():
        if r is not None:
            lay["yaxis" if ax == 1 else f"yaxis{ax}"]["range"] = [round(r[0], 6), round(r[1], 6)]
    rep.h(f"{s} track: the replays against the log (paper Figs 5–7, 10–12)")
    if off_notes:
        rep.raw('<p class="warn">The ω, e and u panels show the logged range (+ 25 %). '
                "Replays that leave it are hidden until you click their legend entry "
                "(double-click a panel to rescale it to everything drawn); their full range: "
                + _esc("; ".join(off_notes)) + ".</p>")
    rep.fig(data, lay, linked=True, fid=f"fig-replay-{s}")


def _replays(rep: _Report, run: FieldRun, res: Any) -> None:
    for s in SIDES:
        if f"{s}.omega" in run.data.columns and any(k[1] == s for k in res.traces):
            _replay_side(rep, run, res, s)


def _comparison(rep: _Report, res: Any) -> None:
    from scipy.signal import welch

    rep.h("Comparison (paper Table 2)")
    ctrls = list(dict.fromkeys(res.metrics.index.get_level_values("controller")))
    if "aitsm" in ctrls and len(ctrls) > 1:
        t2 = res.table2("aitsm", [c for c in ctrls if c != "aitsm"]).reset_index()
        t2.insert(2, "unit", "rad/s")
        labels = {c: f"improvement of aitsm vs {c[len('improvement_vs_'):-len('_pct')]} [%]"
                  for c in t2.columns if str(c).startswith("improvement_vs_")}
        rep.raw(_table(t2, labels=labels, caption=(
            "Table 2 form: MAXE and RMSE per side and controller; improvement = (baseline − "
            "aitsm) / baseline, positive when the replayed AITSM tracks better")))
    met = res.metrics.reset_index()
    cols = ["controller", "side", "rmse", "maxe", "iae", "tv_rate", "hf_share", "reversal_rate",
            "saturated_share", "verdict", "diverged_at"]
    rep.raw(_table(met[[c for c in cols if c in met.columns]],
                   caption="every controller (logged: the log itself) per side: tracking, "
                           "chattering and verdict"))
    if res.stability is not None and len(res.stability):
        st = res.stability.reset_index()[["controller", "side", "predicted", "reason"]]
        rep.raw(_table(st, labels={"predicted": "predicted stability"},
                       caption="predicted stability of each replay on the plant used"))
    rep.raw("<p>units: rmse, maxe [rad/s]; iae [rad]; tv_rate [V/s]; reversal_rate [1/s]. "
            "Chattering shows in tv_rate, hf_share (energy of u above 10 Hz) and the spectra "
            "below.</p>")
    rep.h("Spectrum of u (where chattering shows)")
    data = []
    fs = 1.0 / res.dt
    for (c, s), tr in res.traces.items():
        u = tr["u"].to_numpy()
        u = u[np.isfinite(u)]
        if u.size < 64:
            continue
        f, pxx = welch(u - u.mean(), fs=fs, nperseg=min(1024, u.size))
        data.append({"type": "scatter", "mode": "lines", "x": f[1:].tolist(),
                     "y": [float(f"{v:.4g}") for v in np.maximum(pxx[1:], 1e-20)],
                     "name": _esc(f"{c} {s}"),
                     "line": {"color": _COLORS.get(c, "#9467bd"),
                              "dash": "solid" if s == "left" else "dot"}})
    if data:
        rep.fig(data, {"height": 380, "xaxis": {"title": {"text": "f [Hz]"}, "type": "log"},
                       "yaxis": {"title": {"text": "PSD of u [V²/Hz]"}, "type": "log"},
                       "margin": {"l": 60, "r": 20, "t": 20, "b": 40}})


def _identification(rep: _Report, run: FieldRun, fit: Any, soil: Mapping[str, Any] | None
                    ) -> None:
    rep.h("Identification")
    rows = []
    for s, f in fit.sides.items():
        rows.append({"side": s, "verdict": f.verdict,
                     "m": f.m, "m 95 %": f"[{f.ci['m'][0]:.4g}, {f.ci['m'][1]:.4g}]"
                     if f.m is not None else "not determined",
                     "n": f.n, "n 95 %": f"[{f.ci['n'][0]:.4g}, {f.ci['n'][1]:.4g}]"
                     if f.n is not None else "not determined",
                     "R²": f.r2, "NRMSE": f.nrmse, "condition": f.condition_number})
    rep.raw(_table(pd.DataFrame(rows), caption="drive fit per side (model CONTROLLERS.md)",
                   labels={"m": "m [V·s²/rad]", "n": "n [V·s/rad]", "NRMSE": "NRMSE [–]",
                           "condition": "condition number (lower: better excited)"}))
    for s, f in fit.sides.items():
        for note in f.notes:
            rep.raw(f"<p>{_esc(s)}: {_esc(note)}</p>")
    data = []
    t = run.t
    for s, f in fit.sides.items():
        if f.simulated is None:
            continue
        col = "#d62728" if s == "left" else "#1f77b4"
        data.append(_trace(t, run.data[f"{s}.omega"].to_numpy(), f"{s} logged", "#444444"))
        data.append(_trace(t, f.simulated, f"{s} simulated by the fit", col, dash="dot"))
    if data:
        lay = _stack_layout(["ω logged vs simulated [rad/s]"], 320)
        rep.fig(data, lay, linked=True)
    if soil:
        rep.h("Soil")
        rep.raw(_table(pd.DataFrame([{"parameter": k, "value": v} for k, v in soil.items()]),
                       caption="soil parameters of the batch's params.toml"))


def _sweep_metric(table: pd.DataFrame, column: str) -> str | None:
    """The metric a sweep table's ``objective`` or ``chatter`` column is the worst side of
    (the table's ``attrs`` when they say, else found from the per-side columns)."""
    from trackan.tune import NUMERIC_METRICS

    named = table.attrs.get(column) if isinstance(table.attrs, Mapping) else None
    if isinstance(named, str):
        return named
    v = table[column].to_numpy(np.float64)
    fin = np.isfinite(v)
    if not fin.any():
        return None
    sides = [s for s in SIDES if any(str(c).startswith(f"{s}.") for c in table.columns)]
    for m in NUMERIC_METRICS:
        cols = [f"{s}.{m}" for s in sides]
        if not sides or not all(c in table.columns for c in cols):
            continue
        worst = table[cols].to_numpy(np.float64).max(axis=1)
        if np.allclose(worst[fin], v[fin], rtol=1e-12, atol=0.0, equal_nan=True):
            return m
    return None


def _metric_label(metric: str | None, what: str) -> str:
    if metric is None:
        return f"{what} (worst side)"
    return f"{what}: {metric} [{_METRIC_UNITS.get(metric, '–')}] (worst side)"


def _sweep(rep: _Report, table: pd.DataFrame) -> None:
    from trackan.tune import tied_rows

    rep.h("Sweep")
    if not {"objective", "chatter", "pareto"} <= set(table.columns):
        rep.p("the sweep table lacks objective/chatter/pareto columns; not shown")
        return
    ok = np.isfinite(table["objective"]) & np.isfinite(table["chatter"])
    t = table[ok]
    par = t[t["pareto"]].sort_values("objective")
    obj_m, chat_m = _sweep_metric(table, "objective"), _sweep_metric(table, "chatter")
    x_label, y_label = _metric_label(obj_m, "objective"), _metric_label(chat_m, "chattering index")
    feasible = table["feasible"].to_numpy(bool) if "feasible" in table.columns else ok.to_numpy()
    rep.p(f"{len(table)} gain sets; {int(feasible.sum())} feasible; "
          f"{len(par)} on the Pareto front")
    best, ties = tied_rows(table) if "feasible" in table.columns else (None, [])
    if best is not None:
        tie_text = (f"; tied (same objective and chattering index) with row(s) "
                    f"{', '.join(str(i) for i in ties)}: the choice among them is by row order"
                    if ties else "")
        bo = float(table["objective"].to_numpy(np.float64)[table.index.get_loc(best)])
        bc = float(table["chatter"].to_numpy(np.float64)[table.index.get_loc(best)])
        rep.p(f"best feasible set: row {best}, {x_label} {bo:.4g}, {y_label} {bc:.4g}"
              f"{tie_text}")
    data = [{"type": "scattergl", "mode": "markers", "x": t["objective"].round(6).tolist(),
             "y": t["chatter"].round(4).tolist(), "name": "gain sets",
             "marker": {"size": 4, "color": "#999999"}},
            {"type": "scatter", "mode": "lines+markers", "x": par["objective"].tolist(),
             "y": par["chatter"].tolist(), "name": "Pareto front",
             "marker": {"color": "#d62728"}}]
    rep.fig(data, {"height": 420, "xaxis": {"title": {"text": _esc(x_label)}, "type": "log"},
                   "yaxis": {"title": {"text": _esc(y_label)}, "type": "log"},
                   "margin": {"l": 70, "r": 20, "t": 20, "b": 50}})
    origin = t["origin"] if "origin" in t.columns else pd.Series("sweep", index=t.index)
    swept = t[origin == "sweep"]
    gains = [c for c in swept.columns if "." not in c and c not in
             ("origin", "objective", "chatter", "feasible", "pareto", "variant")
             and pd.api.types.is_numeric_dtype(swept[c]) and swept[c].nunique() > 1]
    others = t[origin != "sweep"]
    if len(others) and gains:
        keep = [c for c in ("origin", *gains, "objective", "chatter", "feasible")
                if c in others.columns]
        ref = others[keep].reset_index()
        rep.raw(_table(ref.rename(columns={"index": "row", "set": "row"}), labels={
            "objective": x_label, "chatter": y_label}, caption=(
                "reference rows (not swept; left out of the parallel coordinates below so "
                "their gains do not stretch the swept axes)")))
    if gains and len(swept):
        obj = np.log10(np.maximum(swept["objective"].to_numpy(np.float64), 1e-12))
        dims = []
        for g in gains:
            v = swept[g].to_numpy(np.float64)
            if v.min() > 0 and v.max() / v.min() > 20:  # a log-spread axis, shown as log10
                dims.append({"label": _esc(f"log10 {g}"), "values": np.round(np.log10(v), 6
                                                                             ).tolist()})
            else:
                dims.append({"label": _esc(g), "values": np.round(v, 6).tolist()})
        dims.append({"label": _esc(f"log10 {obj_m or 'objective'}"),
                     "values": np.round(obj, 4).tolist()})
        rep.fig([{"type": "parcoords", "line": {"color": np.round(obj, 4).tolist(),
                                                "colorscale": "Viridis", "showscale": True,
                                                "colorbar": {"title": {"text": _esc(
                                                    f"log10 {obj_m or 'objective'}")}}},
                  "dimensions": dims}], {"height": 420,
                                         "margin": {"l": 60, "r": 60, "t": 60, "b": 30}})


def build_report(
    source: Any,
    out: str | Path | None = None,
    *,
    controllers: Sequence[str] = ("aitsm", "smc", "pid"),
    gains: Mapping[str, Any] | None = None,
    plant: Any = None,
    sweep: str | Path | pd.DataFrame | None = None,
    identify: bool = True,
    title: str | None = None,
    preset: str | None = None,
    signal_map: Any = None,
    vehicle: Any = None,
    reference_path: Any = None,
) -> str:
    """Build the report (module docstring); write it to ``out`` when given. Returns the HTML.

    ``source``: a `trackan.pipeline.Analysis` (rendered as it is), a FieldRun, a log path, or a
    batch file folder (its ``run.parquet``, with the ``sweep.parquet`` and the soil of the
    ``params.toml`` beside it). Anything but an Analysis goes through `trackan.pipeline.analyse`
    with ``controllers``, ``gains``, ``plant`` (default: the identified plant when it is
    determined, else nominal) and ``identify``.
    ``reference_path``: (N, 2) points [m] of the path the robot was to follow, drawn with the
    logged path (a log does not say which path was planned; for the bundled samples it is
    ``trackan.simulate.sample_follower(kind).path``).
    ``sweep``: a sweep table or its Parquet path, shown when the Analysis holds none.
    A `trackan.compare.Comparison` renders as the comparison page
    (`trackan.compare_report.build_compare_report`)."""
    from trackan.compare import Comparison

    if isinstance(source, Comparison):
        from trackan.compare_report import build_compare_report

        return build_compare_report(source, out, title=title)
    from trackan.files import BatchLayout, read_soil_table
    from trackan.pipeline import Analysis, analyse

    soil = None
    if isinstance(source, Analysis):
        an = source
    else:
        slot = None if isinstance(source, FieldRun) else BatchLayout.of_slot(Path(source))
        if slot is not None:
            run = FieldRun.read_parquet(slot.run)
            if sweep is None and slot.sweep.is_file():
                sweep = slot.sweep
            if plant is None and slot.params.is_file():
                soil = read_soil_table(slot.params)
            source = run
        an = analyse(source, preset=preset, signal_map=signal_map, vehicle=vehicle,
                     identify=identify, controllers=controllers, gains=gains, plant=plant)
    run = an.run
    rep = _Report(title or f"trackan report: {Path(run.meta.source).name}")
    # the first screen: how the logged run went (plant, gains, its metrics and traces)
    _overview(rep, an)
    for note in an.notes:
        rep.p(note)
    _logged(rep, run)
    _path(rep, run, None if reference_path is None else np.asarray(reference_path, np.float64))
    res = an.result
    if res is not None:
        _replays(rep, run, res)
        _comparison(rep, res)
        if res.notes:
            rep.raw("<ul>" + "".join(f"<li>{_esc(n)}</li>" for n in res.notes) + "</ul>")
    if an.fit is not None:
        _identification(rep, run, an.fit, soil)
    _wheel_rate_check(rep, run)
    if an.sweep is not None:
        _sweep(rep, an.sweep.table)
    elif sweep is not None:
        table = sweep if isinstance(sweep, pd.DataFrame) else _read_sweep(Path(sweep))
        _sweep(rep, table)
    _summary(rep, run)
    text = rep.render()
    if out is not None:
        from trackan._atomic import atomic_write_text

        atomic_write_text(out, text)
    return text


def _wheel_rate_check(rep: _Report, run: FieldRun) -> None:
    """For an ArduPilot rover log with the wheel-rate PID terms: ArduPilot's wheel-rate
    controller (`trackan.control.ardupilot_wrc`) replayed with the log's own gains on the
    logged target and measured rates, its FF, P, I, D terms against the logged ones."""
    src = Path(run.meta.source)
    if run.meta.format not in ("bin", "tlog") or not src.is_file():
        return
    from trackan.control.ardupilot_log import logged_terms, read_log_wrc, self_check
    from trackan.errors import TrackanError

    try:
        info = read_log_wrc(src)
        terms = logged_terms(src) if info is not None else {}
    except (OSError, ValueError, TrackanError):
        return
    if info is None or not terms:
        return
    rows: list[dict[str, Any]] = []
    worst = 0.0
    for side, tm in terms.items():
        sc = self_check(tm, info.gains[side], side)
        worst = max(worst, sc.largest)
        rows.append({"side": side, "samples": sc.n, "period [ms]": sc.dt * 1e3,
                     "FF [%]": sc.ff, "P [%]": sc.p, "I [%]": sc.i, "D [%]": sc.d,
                     "largest [%]": sc.largest, "largest logged term [%]": sc.scale})
    rep.h("ArduPilot wheel-rate controller: self-check against the log")
    whence = "found in its parameters" if info.found else "none in the log: ArduPilot defaults"
    rep.p(f"The log's own WRC gains ({whence}), "
          f"replayed on the logged desired and actual wheel rates, against the logged FF, P, "
          f"I and D terms (percent of full throttle): the largest difference is {worst:.3g} %.")
    rep.raw(_table(pd.DataFrame(rows), caption="largest |replayed − logged| per term"))


def _read_sweep(p: Path) -> pd.DataFrame:
    from trackan.errors import LogReadError

    try:
        return pd.read_parquet(p)
    except (OSError, ValueError) as err:
        raise LogReadError(p, f"not a readable sweep table ({err})") from err


def build_index(out_dir: str | Path, reports: Mapping[str, str], results: pd.DataFrame,
                failures: Sequence[tuple[str, str]]) -> Path:
    """``index.html`` of a batch: one summary row per file (how its run went, the best
    replayed controller, the plant used, what could not be done, its report), then the whole
    campaign table; both tables filter as you type and sort by a click on a header (a few
    lines of inline script: the page stays one offline file)."""
    o = Path(out_dir)
    links = "".join(f'<li><a href="{_esc(rel)}">{_esc(Path(f).name)}</a> '
                    f"<code>{_esc(f)}</code></li>" for f, rel in sorted(reports.items()))
    cols = [c for c in ("file", "side", "controller", "m", "n", "identify_verdict", "rmse",
                        "maxe", "tv_rate", "hf_share", "verdict") if c in results.columns]
    table = results[cols].copy() if len(results) else pd.DataFrame(columns=cols)
    if "file" in table.columns:
        table["file"] = [Path(f).name for f in table["file"]]
    fails = "".join(f"<li><code>{_esc(f)}</code>: {_esc(e)}</li>" for f, e in failures)
    summary = _index_summary(results, reports)
    page = (f'<!DOCTYPE html><html lang="en"><head><meta charset="utf-8">'
            f"<title>trackan batch</title><style>table{{border-collapse:collapse}}"
            f"th,td{{border:1px solid #ccc;padding:2px 6px}}th{{cursor:pointer}}</style>"
            f"</head><body>"
            f"<h1>trackan batch: {summary.shape[0]} file(s), {len(reports)} report(s)</h1>"
            f'<p><input id="flt" placeholder="filter rows (file, controller, verdict …)" '
            f'size="50"> click a column header to sort</p>'
            f"<h2>Files</h2>"
            f"{_table(summary, caption='one row per file: rmse [rad/s] worst side')}"
            f"<ul>{links}</ul>"
            f"<h2>Campaign</h2>"
            f"{_table(table, caption='every file × side × controller (results.parquet)')}"
            + (f"<h2>Failed files</h2><ul>{fails}</ul>" if fails else "")
            + f"<script>{_INDEX_JS}</script></body></html>")
    from trackan._atomic import atomic_write_text
    from trackan.files import BatchLayout

    return atomic_write_text(BatchLayout(o).index, page)


_INDEX_JS = """
document.getElementById('flt').addEventListener('input', e => {
  const q = e.target.value.toLowerCase();
  document.querySelectorAll('tbody tr').forEach(r => {
    r.style.display = r.textContent.toLowerCase().includes(q) ? '' : 'none'; });
});
document.querySelectorAll('table').forEach(t => t.querySelectorAll('th').forEach((h, i) => {
  h.addEventListener('click', () => {
    const body = t.tBodies[0]; if (!body) return;
    const rows = Array.from(body.rows), up = h.dataset.up !== '1'; h.dataset.up = up ? '1' : '0';
    const key = r => { const s = r.cells[i] ? r.cells[i].textContent : '';
                       const x = parseFloat(s); return isNaN(x) ? s : x; };
    rows.sort((a, b) => { const x = key(a), y = key(b);
      return (x < y ? -1 : x > y ? 1 : 0) * (up ? 1 : -1); });
    rows.forEach(r => body.appendChild(r)); });
}));
"""


def _index_summary(results: pd.DataFrame, reports: Mapping[str, str]) -> pd.DataFrame:
    """One row per file: the logged run's worst-side RMSE, the best replayed controller by
    worst-side RMSE and its value, the plant source and the notes."""
    cols = ["file", "logged rmse", "best replay", "best rmse", "plant", "notes"]
    if not len(results) or "file" not in results.columns:
        return pd.DataFrame(columns=cols)
    out = []
    for f, grp in results.groupby("file", sort=True):
        worst = (grp.groupby("controller")["rmse"].max() if "rmse" in grp.columns
                 else pd.Series(dtype=float))
        logged = worst.get("logged", math.nan)
        rest = worst.drop(labels=["logged", ""], errors="ignore").dropna()
        best = str(rest.idxmin()) if len(rest) else ""
        out.append({"file": Path(str(f)).name, "logged rmse": logged, "best replay": best,
                    "best rmse": float(rest.min()) if len(rest) else math.nan,
                    "plant": grp["plant_source"].iloc[0] if "plant_source" in grp else "",
                    "notes": grp["notes"].iloc[0] if "notes" in grp else ""})
    return pd.DataFrame(out, columns=cols)


def check_report_source(path: Path) -> None:
    """Refuse a folder that is neither a log (ROS2 bag) nor a batch file folder, and a sweep
    table (it is shown with ``--sweep`` beside the log it was swept on)."""
    if path.is_dir() and not (path / "run.parquet").is_file() and not (
            path / "metadata.yaml").is_file():
        raise ConfigError(f"{path}: a folder to report on holds run.parquet (a batch file "
                          "folder) or metadata.yaml (a ROS2 bag)")
    if path.is_file() and _is_sweep_table(path):
        raise ConfigError(f"{path}: is a sweep table (trackan sweep -o), not a run; report on "
                          f"the log it was swept on and show the table with --sweep: trackan "
                          f"report LOG --sweep {path}")


def _is_sweep_table(path: Path) -> bool:
    """A Parquet file with the sweep's columns (objective, chatter, pareto) and no time."""
    try:
        with path.open("rb") as fh:
            if fh.read(4) != b"PAR1":
                return False
        import pyarrow.parquet as pq

        names = set(pq.read_schema(path).names)
    except (OSError, ValueError, ImportError):
        return False
    return {"objective", "chatter", "pareto"} <= names and "t" not in names


def _render_one(folder: Path, report: Path, kw: Mapping[str, Any]) -> None:
    try:
        build_report(folder, report, **kw)
    except TrackanError as err:
        # as a plain TrackanError: some subclasses (LogReadError) do not survive the pickling
        # back from a worker process, which would break the whole pool
        raise TrackanError(str(err)) from None


def _one_thread() -> None:
    """A worker's kernels run on one thread: the pool is the parallelism (the kernels'
    own threads on top would oversubscribe the CPUs)."""
    import numba

    numba.set_num_threads(1)


def render_reports(jobs: Sequence[tuple[Path, Path]], processes: int = 1, **kw: Any) -> None:
    """`build_report` of each (batch file folder, report path) with the options ``kw``, in
    ``processes`` worker processes (``trackan report OUT`` caps them at the CPU count) or
    here when 1. The workers start from a fork server that has imported the report's modules
    (not forked from this process: the kernels' OpenMP runtime must not be forked), each with
    one kernel thread. On the first error the renders not yet started are cancelled, the
    running ones finish, and the error is raised."""
    if processes <= 1 or len(jobs) <= 1:
        for folder, report in jobs:
            _render_one(folder, report, kw)
        return
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor
    from concurrent.futures.process import BrokenProcessPool

    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(["trackan.pipeline", "trackan.report", "trackan.engine",
                                "trackan.identify"])
    with ProcessPoolExecutor(max_workers=processes, mp_context=ctx,
                             initializer=_one_thread) as pool:
        futs = [pool.submit(_render_one, folder, report, kw) for folder, report in jobs]
        try:
            for f in futs:
                f.result()
        except BrokenProcessPool as err:
            raise TrackanError(f"a report process ended abruptly ({err}); try --workers 1"
                               ) from err
        except BaseException:
            pool.shutdown(wait=True, cancel_futures=True)
            raise
