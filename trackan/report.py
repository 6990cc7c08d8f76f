"""Self-contained HTML reports of a run: what the paper shows in Figs 4–12 and Table 2, for any
log, in one file that opens offline.

`build_report(source, out, ...)` renders a `trackan.pipeline.Analysis`, or runs the pipeline on a
FieldRun, a log path, or a batch output folder of one file (``run.parquet`` with
``params.toml`` and ``sweep.parquet`` beside it) first. The report holds:

* the run summary and the import report (sources, rates, gaps, derived signals, warnings);
* the path (x, y), with the reference path when given;
* per side, one figure of linked panels (zoom one, all follow; the two sides' figures follow
  each other too): ω with ω_ref, the tracking error, the voltage, and AITSM's adaptive
  λ̂, D̂0, D̂1 — for the logged controller and each replayed one;
* the Table 2 comparison (MAXE, RMSE, improvement %) with the chattering indices and
  verdicts, and the spectrum (Welch) of u per controller;
* identification with intervals and the simulated-vs-logged speed; soil values when present;
* for a sweep, the objective vs chattering scatter with its Pareto front, and a
  parallel-coordinates view of the swept gains.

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
from trackan.errors import ConfigError
from trackan.run import SIDES, FieldRun

__all__ = ["DISPLAY_POINTS", "build_index", "build_report", "minmax_downsample"]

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
    if isinstance(v, (int, float, np.floating, np.integer)):
        return format(float(v), fmt)
    return _esc(v)


def _table(df: pd.DataFrame, cls: str = "") -> str:
    head = "".join(f"<th>{_esc(c)}</th>" for c in df.columns)
    rows = "".join("<tr>" + "".join(f"<td>{_num(v)}</td>" for v in r) + "</tr>"
                   for r in df.itertuples(index=False))
    return f'<table class="{cls}"><thead><tr>{head}</tr></thead><tbody>{rows}</tbody></table>'


def _trace(x: np.ndarray, y: np.ndarray, name: str, color: str, *, dash: str | None = None,
           axis: int = 1, legend: bool = True, group: str | None = None) -> dict[str, Any]:
    tx, ty = minmax_downsample(np.asarray(x, np.float64), np.asarray(y, np.float64))
    ty = np.where(np.isfinite(ty), ty, np.nan)
    return {"type": "scattergl" if tx.size > 2000 else "scatter", "mode": "lines",
            "x": np.round(tx, 4).tolist(),
            "y": [None if not math.isfinite(v) else float(f"{v:.5g}") for v in ty],
            "name": _esc(name), "line": {"color": color, "width": 1.2,
                                          **({"dash": dash} if dash else {})},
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

    def fig(self, data: list[dict[str, Any]], layout: dict[str, Any], linked: bool = False
            ) -> None:
        fid = f"fig{len(self.figs)}"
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
table.kv td {{ text-align: left; }}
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
    rep.h("Run")
    rep.raw('<table class="kv">' + "".join(f"<tr><th>{_esc(k)}</th><td>{_esc(v)}</td></tr>"
                                for k, v in rows) + "</table>")
    ir = m.import_report
    if ir is None:
        return
    rep.h("Import report")
    if ir.sources:
        df = pd.DataFrame([{"source": s.name, "type": s.type, "seen": s.seen,
                            "decoded": s.decoded, "failed": s.failed, "first [s]": s.first_t,
                            "last [s]": s.last_t, "rate [Hz]": s.rate_hz}
                           for s in ir.sources[:MAX_LISTED]])
        rep.raw(_table(df) + _more(len(ir.sources), "sources"))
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


def _sides(rep: _Report, run: FieldRun, res: Any) -> None:
    t = run.t
    for s in SIDES:
        if f"{s}.omega" not in run.data.columns:
            continue
        rep.h(f"{s} track: speed, error, voltage (paper Figs 5–7, 10–12)")
        titles = ["ω [rad/s]", "e = ω − ω_ref [rad/s]", "u [V]"]
        has_aitsm = res is not None and ("aitsm", s) in res.traces
        if has_aitsm:
            titles += ["λ̂ (AITSM)", "D̂0, D̂1 (AITSM)"]
        data: list[dict[str, Any]] = []
        # replayed controllers first, the log on top: later traces are drawn over earlier ones
        if res is not None:
            for c in dict.fromkeys(k[0] for k in res.traces):
                if (c, s) not in res.traces:
                    continue
                tr = res.trace(c, s)
                tt = tr.index.to_numpy()
                col = _COLORS.get(c, "#9467bd")
                name = f"replayed {c}"
                data.append(_trace(tt, tr["omega"].to_numpy(), name, col, group=name))
                data.append(_trace(tt, tr["e"].to_numpy(), name, col, axis=2, legend=False,
                                   group=name))
                data.append(_trace(tt, tr["u"].to_numpy(), name, col, axis=3, legend=False,
                                   group=name))
                if c == "aitsm":
                    data.append(_trace(tt, tr["lambda_hat"].to_numpy(), "λ̂", col, axis=4,
                                       legend=False, group=name))
                    data.append(_trace(tt, tr["d0_hat"].to_numpy(), "D̂0", col, axis=5,
                                       legend=False, group=name))
                    data.append(_trace(tt, tr["d1_hat"].to_numpy(), "D̂1", "#8c564b", axis=5,
                                       legend=False, group=name, dash="dot"))
        w = run.data[f"{s}.omega"].to_numpy()
        if f"{s}.omega_ref" in run.data.columns:
            ref = run.data[f"{s}.omega_ref"].to_numpy()
            data.append(_trace(t, w - ref, "logged", _COLORS["logged"], axis=2, legend=False))
        data.append(_trace(t, w, "logged", _COLORS["logged"]))
        if f"{s}.omega_ref" in run.data.columns:
            data.append(_trace(t, ref, "ω_ref", _COLORS["ref"], dash="dash"))
        if f"{s}.u" in run.data.columns:
            data.append(_trace(t, run.data[f"{s}.u"].to_numpy(), "logged", _COLORS["logged"],
                               axis=3, legend=False))
        rep.fig(data, _stack_layout(titles), linked=True)


def _comparison(rep: _Report, res: Any) -> None:
    from scipy.signal import welch

    rep.h("Comparison (paper Table 2)")
    ctrls = list(dict.fromkeys(res.metrics.index.get_level_values("controller")))
    if "aitsm" in ctrls and len(ctrls) > 1:
        t2 = res.table2("aitsm", [c for c in ctrls if c != "aitsm"])
        rep.raw(_table(t2.reset_index() if t2.index.name else t2))
    met = res.metrics.reset_index()
    cols = ["controller", "side", "rmse", "maxe", "iae", "tv_rate", "hf_share", "reversal_rate",
            "saturated_share", "verdict", "diverged_at"]
    rep.raw(_table(met[[c for c in cols if c in met.columns]]))
    if res.stability is not None and len(res.stability):
        st = res.stability.reset_index()[["controller", "side", "predicted", "reason"]]
        rep.raw(_table(st))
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
                     "R²": f.r2, "NRMSE": f.nrmse, "excitation": f.condition})
    rep.raw(_table(pd.DataFrame(rows)))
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
        rep.raw(_table(pd.DataFrame([{"parameter": k, "value": v} for k, v in soil.items()])))


def _sweep(rep: _Report, table: pd.DataFrame) -> None:
    rep.h("Sweep")
    if not {"objective", "chatter", "pareto"} <= set(table.columns):
        rep.p("the sweep table lacks objective/chatter/pareto columns; not shown")
        return
    ok = np.isfinite(table["objective"]) & np.isfinite(table["chatter"])
    t = table[ok]
    par = t[t["pareto"]].sort_values("objective")
    rep.p(f"{len(table)} gain sets; {int(table['feasible'].sum())} feasible; "
          f"{len(par)} on the Pareto front")
    data = [{"type": "scattergl", "mode": "markers", "x": t["objective"].round(6).tolist(),
             "y": t["chatter"].round(4).tolist(), "name": "gain sets",
             "marker": {"size": 4, "color": "#999999"}},
            {"type": "scatter", "mode": "lines+markers", "x": par["objective"].tolist(),
             "y": par["chatter"].tolist(), "name": "Pareto front",
             "marker": {"color": "#d62728"}}]
    rep.fig(data, {"height": 420, "xaxis": {"title": {"text": "objective (worst side)"},
                                            "type": "log"},
                   "yaxis": {"title": {"text": "chattering index (worst side)"},
                             "type": "log"},
                   "margin": {"l": 60, "r": 20, "t": 20, "b": 40}})
    gains = [c for c in t.columns if "." not in c and c not in
             ("origin", "objective", "chatter", "feasible", "pareto", "variant")
             and pd.api.types.is_numeric_dtype(t[c]) and t[c].nunique() > 1]
    if gains:
        obj = np.log10(np.maximum(t["objective"].to_numpy(np.float64), 1e-12))
        dims = [{"label": _esc(g), "values": t[g].round(6).tolist()} for g in gains]
        dims.append({"label": "log10 objective", "values": np.round(obj, 4).tolist()})
        rep.fig([{"type": "parcoords", "line": {"color": np.round(obj, 4).tolist(),
                                                "colorscale": "Viridis", "showscale": True},
                  "dimensions": dims}], {"height": 420})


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
    ``sweep``: a sweep table or its Parquet path, shown when the Analysis holds none."""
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
    _summary(rep, run)
    _path(rep, run, None if reference_path is None else np.asarray(reference_path, np.float64))
    for note in an.notes:
        rep.p(note)
    res = an.result
    _sides(rep, run, res)
    if res is not None:
        _comparison(rep, res)
        if res.notes:
            rep.raw("<ul>" + "".join(f"<li>{_esc(n)}</li>" for n in res.notes) + "</ul>")
    if an.fit is not None:
        _identification(rep, run, an.fit, soil)
    if an.sweep is not None:
        _sweep(rep, an.sweep.table)
    elif sweep is not None:
        table = sweep if isinstance(sweep, pd.DataFrame) else _read_sweep(Path(sweep))
        _sweep(rep, table)
    text = rep.render()
    if out is not None:
        from trackan._atomic import atomic_write_text

        atomic_write_text(out, text)
    return text


def _read_sweep(p: Path) -> pd.DataFrame:
    from trackan.errors import LogReadError

    try:
        return pd.read_parquet(p)
    except (OSError, ValueError) as err:
        raise LogReadError(p, f"not a readable sweep table ({err})") from err


def build_index(out_dir: str | Path, reports: Mapping[str, str], results: pd.DataFrame,
                failures: Sequence[tuple[str, str]]) -> Path:
    """``index.html`` of a batch: links to each file's report and the campaign table."""
    o = Path(out_dir)
    links = "".join(f'<li><a href="{_esc(rel)}">{_esc(Path(f).name)}</a> '
                    f"<code>{_esc(f)}</code></li>" for f, rel in sorted(reports.items()))
    cols = [c for c in ("file", "side", "controller", "m", "n", "identify_verdict", "rmse",
                        "maxe", "tv_rate", "hf_share", "verdict") if c in results.columns]
    table = results[cols].copy() if len(results) else pd.DataFrame(columns=cols)
    if "file" in table.columns:
        table["file"] = [Path(f).name for f in table["file"]]
    fails = "".join(f"<li><code>{_esc(f)}</code>: {_esc(e)}</li>" for f, e in failures)
    page = (f'<!DOCTYPE html><html lang="en"><head><meta charset="utf-8">'
            f"<title>trackan batch</title><style>table{{border-collapse:collapse}}"
            f"th,td{{border:1px solid #ccc;padding:2px 6px}}</style></head><body>"
            f"<h1>trackan batch: {len(reports)} report(s)</h1><ul>{links}</ul>"
            f"<h2>Campaign</h2>{_table(table)}"
            + (f"<h2>Failed files</h2><ul>{fails}</ul>" if fails else "")
            + "</body></html>")
    from trackan._atomic import atomic_write_text
    from trackan.files import BatchLayout

    return atomic_write_text(BatchLayout(o).index, page)


def check_report_source(path: Path) -> None:
    """Refuse a folder that is neither a log (ROS2 bag) nor a batch file folder."""
    if path.is_dir() and not (path / "run.parquet").is_file() and not (
            path / "metadata.yaml").is_file():
        raise ConfigError(f"{path}: a folder to report on holds run.parquet (a batch file "
                          "folder) or metadata.yaml (a ROS2 bag)")
