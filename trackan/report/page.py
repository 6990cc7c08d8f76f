"""Self-contained HTML reports of a run: what the paper shows in Figs 4–12 and Table 2, for any
log, in one file that opens offline.

`build_report(an, out, ...)` renders a `trackan.analysis.analyse.Analysis` (the analysis of a
log, a FieldRun or a batch file folder is `trackan.batch.reports.build_report`'s: it analyses,
then calls this); it reads no log and replays nothing. The first screen answers "how did my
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

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from scipy.signal import welch

from trackan._atomic import atomic_write_text
from trackan.analysis.analyse import Analysis
from trackan.analysis.compare import Comparison
from trackan.analysis.files import BatchLayout
from trackan.analysis.firmware import FirmwareCheck
from trackan.analysis.sweep import NUMERIC_METRICS, tied_rows
from trackan.errors import ConfigError, LogReadError
from trackan.report._html import (
    COLORS,
    DISPLAY_POINTS,
    METRIC_LABELS,
    METRIC_UNITS,
    Page,
    esc,
    html_table,
    kv,
    minmax_downsample,
    stack_layout,
    trace,
)
from trackan.report.compare import build_compare_report
from trackan.run import SIDES, FieldRun

__all__ = ["DISPLAY_POINTS", "METRIC_LABELS", "build_index", "build_report", "minmax_downsample"]


# -- sections -----------------------------------------------------------------------------------


def _summary(rep: Page, run: FieldRun) -> None:
    m = run.meta
    rows = [("source", m.source), ("format", m.format), ("samples", len(run.data)),
            ("duration [s]", f"{run.duration:.3f}"), ("control period dt [s]", f"{run.dt:g}"),
            ("start", m.start_time.isoformat() if m.start_time else "–"),
            ("vehicle", f"r_s = {m.vehicle.sprocket_radius:g} m, B = {m.vehicle.track_gauge:g}"
                        f" m, L = {m.vehicle.track_length:g} m, b = {m.vehicle.track_width:g} m"),
            ("signals", ", ".join(run.data.columns))]
    rep.h("Run details")
    rep.raw(kv(rows, "the run as read"))
    ir = m.import_report
    if ir is None:
        return
    rep.h("Import report")
    if ir.sources:
        df = pd.DataFrame([{"source": s.name, "type": s.type, "seen": s.seen,
                            "decoded": s.decoded, "failed": s.failed, "first [s]": s.first_t,
                            "last [s]": s.last_t, "rate [Hz]": s.rate_hz}
                           for s in ir.sources[:MAX_LISTED]])
        rep.raw(html_table(df, caption="sources of the log: messages seen and decoded")
                + _more(len(ir.sources), "sources"))
    for label, items, cls in (("derived", ir.derived, ""), ("gaps", ir.gaps, "warn"),
                              ("missing", ir.missing, "warn"), ("warnings", ir.warnings, "warn")):
        if items:
            lis = "".join(f"<li>{esc(x)}</li>" for x in items[:MAX_LISTED])
            rep.raw(f'<p class="{cls}"><b>{label}</b></p><ul class="{cls}">{lis}</ul>'
                    + _more(len(items), label))
    if m.signal_map:
        rep.raw("<details><summary>signal map</summary><ul>" + "".join(
            f"<li><code>{esc(k)}</code>: {esc(v)}</li>" for k, v in m.signal_map[:MAX_LISTED])
                + "</ul>" + _more(len(m.signal_map), "signal map entries") + "</details>")


#: Sources, warnings, gaps … of the import report shown at most (each list).
MAX_LISTED = 200


def _more(n: int, what: str) -> str:
    """The line under a list cut at `MAX_LISTED`."""
    if n <= MAX_LISTED:
        return ""
    return (f'<p class="warn">… and {n - MAX_LISTED:,} more {esc(what)} ({n:,} in all; '
            "the run's import report holds every one)</p>")


def _path(rep: Page, run: FieldRun, ref: np.ndarray | None) -> None:
    if not {"x", "y"} <= set(run.data.columns):
        return
    rep.h("Path (paper Figs 4, 9)")
    x, y = run.data["x"].to_numpy(), run.data["y"].to_numpy()
    step = max(1, x.size // DISPLAY_POINTS)
    data = [{"type": "scatter", "mode": "lines", "x": np.round(x[::step], 3).tolist(),
             "y": np.round(y[::step], 3).tolist(), "name": "logged",
             "line": {"color": COLORS["logged"]}}]
    if ref is not None:
        data.append({"type": "scatter", "mode": "lines", "x": ref[:, 0].tolist(),
                     "y": ref[:, 1].tolist(), "name": "reference path",
                     "line": {"color": COLORS["ref"], "dash": "dash"}})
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
    return "defaults" if default else "given"


def _gains_text(gains: Any) -> str:
    d = gains.to_dict() if hasattr(gains, "to_dict") else dict(gains)
    return ", ".join(f"{k} = {v:g}" if isinstance(v, int | float) and not isinstance(v, bool)
                     else f"{k} = {v}" for k, v in d.items())


def _logged_rows(res: Any) -> pd.DataFrame | None:
    if res is None or "logged" not in set(res.metrics.index.get_level_values("controller")):
        return None
    rows: pd.DataFrame = res.metrics.xs("logged", level="controller").reset_index()
    return rows


def _overview(rep: Page, an: Any) -> None:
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
    rep.raw(kv(rows, "plant and gains used by this report"))
    logged = _logged_rows(res)
    if logged is None:
        why = ("no replay ran" if res is None else "the run has no logged ω and u per side")
        rep.p(f"no metrics of the logged run: {why}")
        return
    cols = ["side", "rmse", "maxe", "iae", "tv_rate", "hf_share", "reversal_rate",
            "saturated_share", "verdict"]
    rep.raw(html_table(logged[[c for c in cols if c in logged.columns]],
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


def _logged(rep: Page, run: FieldRun) -> None:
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
            data.append(trace(t, ref, f"ω_ref {s}", COLORS["ref"], dash="dash", axis=i + 1))
            data.append(trace(t, w - ref, f"e {s}", col, axis=len(sides) + 1,
                               group=f"logged {s}", legend=False))
        data.append(trace(t, w, f"logged {s}", col, axis=i + 1, group=f"logged {s}"))
        if f"{s}.u" in cols:
            data.append(trace(t, run.data[f"{s}.u"].to_numpy(), f"u {s}", col,
                               axis=len(titles), group=f"logged {s}", legend=False))
    lay = stack_layout(titles, 150)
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


def _replay_side(rep: Page, run: FieldRun, res: Any, s: str) -> None:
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
    # an adaptive controller's estimates (AITSM's λ̂, D̂0, D̂1), read from the traces' columns
    if any("lambda_hat" in tr.columns for (_c, sd), tr in res.traces.items() if sd == s):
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
        col = COLORS.get(c, "#9467bd")
        group = f"replayed {c}"
        name = group + (f" (off the plot: {', '.join(off)}; click to show)" if off else "")
        kw: dict[str, Any] = {"group": group, "opacity": 0.75}
        hidden = len(data)
        data.append(trace(tt, series[1], name, col, **kw))
        data.append(trace(tt, series[2], name, col, axis=2, legend=False, **kw))
        data.append(trace(tt, series[3], name, col, axis=3, legend=False, **kw))
        if "lambda_hat" in tr.columns:
            data.append(trace(tt, tr["lambda_hat"].to_numpy(), "λ̂", col, axis=4,
                               legend=False, **kw))
            data.append(trace(tt, tr["d0_hat"].to_numpy(), "D̂0", col, axis=5, legend=False,
                               **kw))
            data.append(trace(tt, tr["d1_hat"].to_numpy(), "D̂1", "#8c564b", axis=5,
                               legend=False, dash="dot", **kw))
        if off:  # marked and hidden until asked for: it would cover the log
            for d in data[hidden:]:
                d["visible"] = "legendonly"
    lw: dict[str, Any] = {"width": 1.8, "group": "logged"}
    if ref is not None:
        data.append(trace(t, w - ref, "logged", COLORS["logged"], axis=2, legend=False, **lw))
    data.append(trace(t, w, "logged", COLORS["logged"], **lw))
    if ref is not None:
        data.append(trace(t, ref, "ω_ref", COLORS["ref"], dash="dash"))
    if u is not None:
        data.append(trace(t, u, "logged", COLORS["logged"], axis=3, legend=False, **lw))
    lay = stack_layout(titles)
    for ax, r in ranges.items():
        if r is not None:
            lay["yaxis" if ax == 1 else f"yaxis{ax}"]["range"] = [round(r[0], 6), round(r[1], 6)]
    rep.h(f"{s} track: the replays against the log (paper Figs 5–7, 10–12)")
    if off_notes:
        rep.raw('<p class="warn">The ω, e and u panels show the logged range (+ 25 %). '
                "Replays that leave it are hidden until you click their legend entry "
                "(double-click a panel to rescale it to everything drawn); their full range: "
                + esc("; ".join(off_notes)) + ".</p>")
    rep.fig(data, lay, linked=True, fid=f"fig-replay-{s}")


def _replays(rep: Page, run: FieldRun, res: Any) -> None:
    for s in SIDES:
        if f"{s}.omega" in run.data.columns and any(k[1] == s for k in res.traces):
            _replay_side(rep, run, res, s)


def _comparison(rep: Page, res: Any, proposed: str | None) -> None:

    rep.h("Comparison (paper Table 2)")
    ctrls = list(dict.fromkeys(res.metrics.index.get_level_values("controller")))
    if proposed is not None and proposed in ctrls and len(ctrls) > 1:
        t2 = res.table2(proposed, [c for c in ctrls if c != proposed]).reset_index()
        t2.insert(2, "unit", "rad/s")
        labels = {c: f"improvement of {proposed} vs {c[len('improvement_vs_'):-len('_pct')]} [%]"
                  for c in t2.columns if str(c).startswith("improvement_vs_")}
        rep.raw(html_table(t2, labels=labels, caption=(
            "Table 2 form: MAXE and RMSE per side and controller; improvement = (baseline − "
            f"{proposed}) / baseline, positive when the replayed {proposed} tracks better")))
    met = res.metrics.reset_index()
    cols = ["controller", "side", "rmse", "maxe", "iae", "tv_rate", "hf_share", "reversal_rate",
            "saturated_share", "verdict", "diverged_at"]
    rep.raw(html_table(met[[c for c in cols if c in met.columns]],
                   caption="every controller (logged: the log itself) per side: tracking, "
                           "chattering and verdict"))
    if res.stability is not None and len(res.stability):
        st = res.stability.reset_index()[["controller", "side", "predicted", "reason"]]
        rep.raw(html_table(st, labels={"predicted": "predicted stability"},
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
                     "name": esc(f"{c} {s}"),
                     "line": {"color": COLORS.get(c, "#9467bd"),
                              "dash": "solid" if s == "left" else "dot"}})
    if data:
        rep.fig(data, {"height": 380, "xaxis": {"title": {"text": "f [Hz]"}, "type": "log"},
                       "yaxis": {"title": {"text": "PSD of u [V²/Hz]"}, "type": "log"},
                       "margin": {"l": 60, "r": 20, "t": 20, "b": 40}})


def _identification(rep: Page, run: FieldRun, fit: Any, soil: Mapping[str, Any] | None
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
    rep.raw(html_table(pd.DataFrame(rows), caption="drive fit per side (model docs/controllers.md)",
                   labels={"m": "m [V·s²/rad]", "n": "n [V·s/rad]", "NRMSE": "NRMSE [–]",
                           "condition": "condition number (lower: better excited)"}))
    for s, f in fit.sides.items():
        for note in f.notes:
            rep.raw(f"<p>{esc(s)}: {esc(note)}</p>")
    data = []
    t = run.t
    for s, f in fit.sides.items():
        if f.simulated is None:
            continue
        col = "#d62728" if s == "left" else "#1f77b4"
        data.append(trace(t, run.data[f"{s}.omega"].to_numpy(), f"{s} logged", "#444444"))
        data.append(trace(t, f.simulated, f"{s} simulated by the fit", col, dash="dot"))
    if data:
        lay = stack_layout(["ω logged vs simulated [rad/s]"], 320)
        rep.fig(data, lay, linked=True)
    if soil:
        rep.h("Soil")
        rep.raw(html_table(pd.DataFrame([{"parameter": k, "value": v} for k, v in soil.items()]),
                       caption="soil parameters of the batch's params.toml"))


def _sweep_metric(table: pd.DataFrame, column: str) -> str | None:
    """The metric a sweep table's ``objective`` or ``chatter`` column is the worst side of
    (the table's ``attrs`` when they say, else found from the per-side columns)."""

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
    return f"{what}: {metric} [{METRIC_UNITS.get(metric, '–')}] (worst side)"


def _sweep(rep: Page, table: pd.DataFrame) -> None:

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
    rep.fig(data, {"height": 420, "xaxis": {"title": {"text": esc(x_label)}, "type": "log"},
                   "yaxis": {"title": {"text": esc(y_label)}, "type": "log"},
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
        rep.raw(html_table(ref.rename(columns={"index": "row", "set": "row"}), labels={
            "objective": x_label, "chatter": y_label}, caption=(
                "reference rows (not swept; left out of the parallel coordinates below so "
                "their gains do not stretch the swept axes)")))
    if gains and len(swept):
        obj = np.log10(np.maximum(swept["objective"].to_numpy(np.float64), 1e-12))
        dims = []
        for g in gains:
            v = swept[g].to_numpy(np.float64)
            if v.min() > 0 and v.max() / v.min() > 20:  # a log-spread axis, shown as log10
                dims.append({"label": esc(f"log10 {g}"), "values": np.round(np.log10(v), 6
                                                                             ).tolist()})
            else:
                dims.append({"label": esc(g), "values": np.round(v, 6).tolist()})
        dims.append({"label": esc(f"log10 {obj_m or 'objective'}"),
                     "values": np.round(obj, 4).tolist()})
        rep.fig([{"type": "parcoords", "line": {"color": np.round(obj, 4).tolist(),
                                                "colorscale": "Viridis", "showscale": True,
                                                "colorbar": {"title": {"text": esc(
                                                    f"log10 {obj_m or 'objective'}")}}},
                  "dimensions": dims}], {"height": 420,
                                         "margin": {"l": 60, "r": 60, "t": 60, "b": 30}})


def build_report(
    an: Any,
    out: str | Path | None = None,
    *,
    title: str | None = None,
    sweep: str | Path | pd.DataFrame | None = None,
    soil: Mapping[str, Any] | None = None,
    reference_path: Any = None,
    firmware: FirmwareCheck | None = None,
) -> str:
    """Render the page of an Analysis (module docstring); write it to ``out`` when given.
    Returns the HTML.

    ``an``: a `trackan.analysis.analyse.Analysis` (`trackan.analyse` makes one from a log), or
    a `trackan.analysis.compare.Comparison` (the comparison page,
    `trackan.report.compare.build_compare_report`).
    ``sweep``: a sweep table or its Parquet path, shown when the Analysis holds none.
    ``soil``: the soil table of a params file, shown with the identification.
    ``reference_path``: (N, 2) points [m] of the path the robot was to follow, drawn with the
    logged path (a log does not say which path was planned; for the bundled samples it is
    ``trackan.analysis.simulate.sample_follower(kind).path``).
    ``firmware``: the robot's own controller checked against its log
    (`trackan.analysis.firmware.wheel_rate_check`), shown when given.
    Nothing here reads a log or replays a controller."""
    if isinstance(an, Comparison):
        return build_compare_report(an, out, title=title)
    if not isinstance(an, Analysis):
        raise ConfigError(f"build_report renders an Analysis or a Comparison, got "
                          f"{type(an).__name__}: analyse the log first (trackan.analyse)")
    run = an.run
    rep = Page(title or f"trackan report: {Path(run.meta.source).name}")
    # the first screen: how the logged run went (plant, gains, its metrics and traces)
    _overview(rep, an)
    for note in an.notes:
        rep.p(note)
    _logged(rep, run)
    _path(rep, run, None if reference_path is None else np.asarray(reference_path, np.float64))
    res = an.result
    if res is not None:
        _replays(rep, run, res)
        _comparison(rep, res, an.proposed)
        if res.notes:
            rep.raw("<ul>" + "".join(f"<li>{esc(n)}</li>" for n in res.notes) + "</ul>")
    if an.fit is not None:
        _identification(rep, run, an.fit, soil)
    if firmware is not None:
        _wheel_rate_check(rep, firmware)
    if an.sweep is not None:
        _sweep(rep, an.sweep.table)
    elif sweep is not None:
        table_ = sweep if isinstance(sweep, pd.DataFrame) else _read_sweep(Path(sweep))
        _sweep(rep, table_)
    _summary(rep, run)
    text = rep.render()
    if out is not None:
        atomic_write_text(out, text)
    return text


def _wheel_rate_check(rep: Page, check: FirmwareCheck) -> None:
    """ArduPilot's wheel-rate controller replayed with the log's own gains on the logged target
    and measured rates: its FF, P, I, D terms against the logged ones."""
    rep.h("ArduPilot wheel-rate controller: self-check against the log")
    rep.p(f"The log's own WRC gains ({check.whence}), "
          f"replayed on the logged desired and actual wheel rates, against the logged FF, P, "
          f"I and D terms (percent of full throttle): the largest difference is "
          f"{check.worst:.3g} %.")
    rep.raw(html_table(check.rows, caption="largest |replayed − logged| per term"))


def _read_sweep(p: Path) -> pd.DataFrame:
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
    links = "".join(f'<li><a href="{esc(rel)}">{esc(Path(f).name)}</a> '
                    f"<code>{esc(f)}</code></li>" for f, rel in sorted(reports.items()))
    cols = [c for c in ("file", "side", "controller", "m", "n", "identify_verdict", "rmse",
                        "maxe", "tv_rate", "hf_share", "verdict") if c in results.columns]
    table = results[cols].copy() if len(results) else pd.DataFrame(columns=cols)
    if "file" in table.columns:
        table["file"] = [Path(f).name for f in table["file"]]
    fails = "".join(f"<li><code>{esc(f)}</code>: {esc(e)}</li>" for f, e in failures)
    summary = _index_summary(results, reports)
    page = (f'<!DOCTYPE html><html lang="en"><head><meta charset="utf-8">'
            f"<title>trackan batch</title><style>table{{border-collapse:collapse}}"
            f"th,td{{border:1px solid #ccc;padding:2px 6px}}th{{cursor:pointer}}</style>"
            f"</head><body>"
            f"<h1>trackan batch: {summary.shape[0]} file(s), {len(reports)} report(s)</h1>"
            f'<p><input id="flt" placeholder="filter rows (file, controller, verdict …)" '
            f'size="50"> click a column header to sort</p>'
            f"<h2>Files</h2>"
            f"{html_table(summary, caption='one row per file: rmse [rad/s] worst side')}"
            f"<ul>{links}</ul>"
            f"<h2>Campaign</h2>"
            f"{html_table(table, caption='every file × side × controller (results.parquet)')}"
            + (f"<h2>Failed files</h2><ul>{fails}</ul>" if fails else "")
            + f"<script>{_INDEX_JS}</script></body></html>")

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


