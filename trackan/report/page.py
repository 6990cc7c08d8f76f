"""Self-contained HTML reports of a run, for any log, in one file that opens offline.

`build_report(an, out, ...)` renders a `trackan.analysis.analyse.Analysis` (the analysis of a
log, a FieldRun or a batch file folder is `trackan.batch.reports.build_report`'s: it analyses,
then calls this); it reads no log and replays nothing. The first screen answers "how did my
run go" (`trackan.report.overview`); the report holds, in this order:

* how the run went: the logged run's RMSE and MAXE per side with its verdict in plain words;
  what would do better and how sure (each replayed controller's predicted figures with their
  intervals, against the logged run); the plant (m, n per side, with units, and whether the
  log determines each);
* how the report was made: the plant model, the gains of each replayed controller with their
  source, the replay's clock, limit and load; the analysis' notes;
* the logged run: ω with ω_ref, the tracking error and the voltage of each side; the path
  (x, y), with the reference path when given;
* per side, one figure of linked panels (zoom one, all follow; every time-axis figure follows
  the others): the replays' ω, error and voltage with the logged trace on top, and an adaptive
  controller's estimates (AITSM's λ̂ [1/s], D̂0 [rad/s²], D̂1 [1/s]), each in its own panel when
  it moves, else said in one line (with why, when the trace and gains say). The ω, e and u
  axes are drawn to the logged range (+ 25 %): a replay that leaves it (a saturating one at
  ±24 V) is named in the legend and in a note with its full range, and hidden until its
  legend entry is clicked, instead of covering the log;
* every controller against the logged run: MAXE and RMSE per side with the improvement of
  the proposed controller (the paper's Table 2 layout), the chattering indices and verdicts
  (every column with its unit), and the spectrum (Welch) of u of the replays and of the log;
* identification with intervals and the simulated-vs-logged speed (or one line saying why
  there is none); soil values when present;
* for a sweep, the objective vs chattering scatter (axes name the metric and unit) with its
  Pareto front, the best set (ties flagged) and the logged run, and a parallel-coordinates view
  of the swept gain sets (reference rows such as Table 1 listed apart, so they do not squeeze
  the axes; the colour bar beside the axes, never over them);
* the run details and the import report (sources, rates, gaps, derived signals, warnings).

Headings say what a panel shows (no figure numbers); a panel with nothing to show is not
drawn flat or empty: one line says why it is missing.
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
from trackan.report.overview import overview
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
    rep.h("Path driven (x, y)")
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


def _setup(rep: Page, an: Any) -> None:
    """How the figures were made: the log, the plant model, the gains of each replayed
    controller and where they came from, the replay's clock, limit and load."""
    run, res = an.run, an.result
    rows: list[tuple[str, Any]] = [
        ("log", run.meta.source),
        ("duration [s], samples, control rate [Hz]",
         f"{run.duration:.3f}, {len(run.data):,}, {1.0 / run.dt:g}")]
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
    src = _PLANT_SOURCES.get(an.plant_source, an.plant_source)
    for s, p in an.plant.items():
        lag = f", dead time {p.lag * 1e3:.2f} ms" if p.lag else ""
        what = (" (the one-track drive fit; the coupled plant's m, n are in the plant table "
                "above)" if model == "coupled" and cp is not None else "")
        rows.append((f"plant, {s} side{what}", f"m = {p.m:.5g} V·s²/rad, n = {p.n:.5g} "
                                               f"V·s/rad{lag} ({src})"))
    if res is not None:
        for c, g in res.gains.items():
            rows.append((f"gains, {c}: {_gains_label(an, c, g)}", _gains_text(g)))
        rows.append(("replay", f"{res.rate_hz:g} Hz, u limit ±{res.u_max:g} V, load "
                               f"{res.disturbance}"))
    rep.h("How this report was made: plant model, gains, replay")
    rep.raw(kv(rows, "plant and gains used by this report"))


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
    if not has_e:
        rep.p("The log has no reference ω_ref: no tracking-error panel.")
    if not has_u:
        rep.p("The log has no voltage u: no voltage panel.")
    rep.fig(data, lay, linked=True, fid="fig-logged")


#: an adaptive controller's estimates, by trace column: symbol, unit, the gain whose dead zone
#: on |s| holds it still (docs/controllers.md §3: D̂ adapts while |s| ≥ ε1, λ̂ while |s| ≥ ε2)
_ESTIMATES = {"lambda_hat": ("λ̂", "1/s", "eps2", "ε2"), "d0_hat": ("D̂0", "rad/s²", "eps1", "ε1"),
              "d1_hat": ("D̂1", "1/s", "eps1", "ε1")}


def _flat(y: np.ndarray) -> bool:
    """Whether a series has nothing to show: no finite value, or one value throughout."""
    fin = y[np.isfinite(y)]
    return not fin.size or float(fin.max() - fin.min()) <= 1e-9 * max(1.0, float(
        np.abs(fin).max()))


def _still_estimates(res: Any, c: str, s: str, tr: pd.DataFrame, cols: Sequence[str]) -> str:
    """One line: which estimates of controller ``c`` stay constant on side ``s`` (so they are
    not drawn), and why, when the trace and the gains say."""
    vals = []
    for col in cols:
        sym, unit, _g, _t = _ESTIMATES[col]
        fin = tr[col].to_numpy(np.float64)
        fin = fin[np.isfinite(fin)]
        vals.append(f"{sym} at {fin[0]:.4g} {unit}" if fin.size else f"{sym} without a value")
    line = (f"{c.upper()}'s {' and '.join(_ESTIMATES[c_][0] for c_ in cols)} stay constant "
            f"on the {s} track ({', '.join(vals)}), so no panel is drawn for "
            f"{'them' if len(cols) > 1 else 'it'}")
    gain = {_ESTIMATES[c_][2:] for c_ in cols}
    g = res.gains.get(c)
    if len(gain) == 1 and "s" in tr.columns and g is not None:
        name, sym = next(iter(gain))
        thr = getattr(g, name, None)
        sv = tr["s"].to_numpy(np.float64)
        sv = np.abs(sv[np.isfinite(sv)])
        if isinstance(thr, int | float) and sv.size:
            line += (f": {'they adapt' if len(cols) > 1 else 'it adapts'} only while the "
                     f"sliding variable |s| ≥ {sym} = {thr:g} rad/s, and |s| reached at most "
                     f"{sv.max():.3g} rad/s on this run")
    return line + "."


def _replay_side(rep: Page, run: FieldRun, res: Any, s: str) -> None:
    """One side's replays with the logged trace on top; the ω, e and u panels are drawn to the
    logged range, and a replay that leaves it is named in the legend and in a note. An
    adaptive controller's estimates get a panel each (with its unit) when they move; one that
    stays constant is said in a line instead of a flat panel."""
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
    ctrls = [c for c in dict.fromkeys(k[0] for k in res.traces) if (c, s) in res.traces]
    # the estimates that move get a panel (axis 4 on); constant ones a line
    est_axis: dict[str, int] = {}
    still: list[str] = []
    for col, (sym, unit, _g, _t) in _ESTIMATES.items():
        owners = [c for c in ctrls if col in res.trace(c, s).columns]
        if owners and any(not _flat(res.trace(c, s)[col].to_numpy(np.float64))
                          for c in owners):
            titles.append(f"{sym} [{unit}] ({', '.join(c.upper() for c in owners)})")
            est_axis[col] = len(titles)
    for c in ctrls:
        tr = res.trace(c, s)
        flat = [col for col in _ESTIMATES if col in tr.columns and col not in est_axis]
        if flat:
            still.append(_still_estimates(res, c, s, tr, flat))
    data: list[dict[str, Any]] = []
    off_notes: list[str] = []
    # replayed controllers first, the log on top: later traces are drawn over earlier ones
    for c in ctrls:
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
        for est, ax in est_axis.items():
            if est in tr.columns:
                data.append(trace(tt, tr[est].to_numpy(), f"{_ESTIMATES[est][0]} {c}", col,
                                  axis=ax, legend=False, **kw))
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
    rep.h(f"{s.capitalize()} track: each controller replayed against the logged run")
    if u is None:
        rep.p("The log has no voltage u of this side: the u panel shows the replays only.")
    if off_notes:
        rep.raw('<p class="warn">The ω, e and u panels show the logged range (+ 25 %). '
                "Replays that leave it are hidden until you click their legend entry "
                "(double-click a panel to rescale it to everything drawn); their full range: "
                + esc("; ".join(off_notes)) + ".</p>")
    for line in still:
        rep.p(line)
    rep.fig(data, lay, linked=True, fid=f"fig-replay-{s}")


def _replays(rep: Page, run: FieldRun, res: Any) -> None:
    for s in SIDES:
        if f"{s}.omega" in run.data.columns and any(k[1] == s for k in res.traces):
            _replay_side(rep, run, res, s)


def _comparison(rep: Page, run: FieldRun, res: Any, proposed: str | None) -> None:
    rep.h("Every controller against the logged run: tracking and chattering")
    ctrls = list(dict.fromkeys(res.metrics.index.get_level_values("controller")))
    if proposed is not None and proposed in ctrls and len(ctrls) > 1:
        t2 = res.table2(proposed, [c for c in ctrls if c != proposed]).reset_index()
        t2.insert(2, "unit", "rad/s")
        labels = {c: f"improvement of {proposed} vs {c[len('improvement_vs_'):-len('_pct')]} [%]"
                  for c in t2.columns if str(c).startswith("improvement_vs_")}
        rep.raw(html_table(t2, labels=labels, caption=(
            "MAXE and RMSE per side and controller, and how much better "
            f"{proposed} does: improvement = (baseline − "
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
    _spectrum(rep, run, res)


def _psd(u: np.ndarray, fs: float) -> tuple[np.ndarray, np.ndarray] | None:
    """Welch's PSD of u about its mean [V²/Hz] without the zero frequency; None when u holds
    fewer than 64 finite samples or is constant."""
    u = u[np.isfinite(u)]
    if u.size < 64 or _flat(u):
        return None
    f, pxx = welch(u - u.mean(), fs=fs, nperseg=min(1024, u.size))
    return f[1:], np.maximum(pxx[1:], 1e-20)


def _spectrum(rep: Page, run: FieldRun, res: Any) -> None:
    """The spectrum of u of every replay and of the logged run, per side."""
    rep.h("Spectrum of u (where chattering shows)")
    data = []
    missing = []
    for (c, s), tr in res.traces.items():
        got = _psd(tr["u"].to_numpy(np.float64), 1.0 / res.dt)
        if got is None:
            missing.append(f"{c} {s}")
            continue
        data.append({"type": "scatter", "mode": "lines", "x": got[0].tolist(),
                     "y": [float(f"{v:.4g}") for v in got[1]], "name": esc(f"{c} {s}"),
                     "line": {"color": COLORS.get(c, "#9467bd"),
                              "dash": "solid" if s == "left" else "dot"}})
    no_u = []
    for s in SIDES:
        if f"{s}.u" not in run.data.columns:
            no_u.append(s)
            continue
        got = _psd(run.data[f"{s}.u"].to_numpy(np.float64), 1.0 / run.dt)
        if got is None:
            missing.append(f"logged {s}")
            continue
        data.append({"type": "scatter", "mode": "lines", "x": got[0].tolist(),
                     "y": [float(f"{v:.4g}") for v in got[1]], "name": esc(f"logged {s}"),
                     "line": {"color": _LOGGED_SIDE_COLORS[s], "width": 2,
                              "dash": "solid" if s == "left" else "dot"}})
    if no_u:
        rep.p(f"The log has no voltage u of the {' and '.join(no_u)} side: the spectrum "
              "shows the replays only there.")
    if missing:
        rep.p("Not in the spectrum (fewer than 64 finite samples of u, or u constant): "
              + ", ".join(missing) + ".")
    if not data:
        rep.p("No spectrum: no u, logged or replayed, has a spectrum to show.")
        return
    rep.fig(data, {"height": 380, "xaxis": {"title": {"text": "f [Hz]"}, "type": "log"},
                   "yaxis": {"title": {"text": "PSD of u [V²/Hz]"}, "type": "log"},
                   "margin": {"l": 60, "r": 20, "t": 20, "b": 40}})


def _identification(rep: Page, run: FieldRun, fit: Any, soil: Mapping[str, Any] | None
                    ) -> None:
    rep.h("Identification: the drive model fitted to this log")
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
                           "m 95 %": "m 95 % [V·s²/rad]", "n 95 %": "n 95 % [V·s/rad]",
                           "R²": "R² [–]",
                           "condition": "condition number [–] (lower: better excited)"}))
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


def _logged_point(table: pd.DataFrame, res: Any, obj_m: str | None, chat_m: str | None
                  ) -> tuple[float, float] | None:
    """The logged run's own (objective, chattering index) as the sweep measures them: the
    worst of the sides the table holds; None when the replay gave no logged row or either
    metric is not known."""
    if res is None or obj_m is None or chat_m is None:
        return None
    if "logged" not in set(res.metrics.index.get_level_values("controller")):
        return None
    rows = res.metrics.xs("logged", level="controller")
    sides = [s for s in SIDES if f"{s}.{obj_m}" in table.columns and s in rows.index]
    if not sides or obj_m not in rows.columns or chat_m not in rows.columns:
        return None
    o = rows.loc[sides, obj_m].to_numpy(np.float64)
    c = rows.loc[sides, chat_m].to_numpy(np.float64)
    if not (np.isfinite(o).all() and np.isfinite(c).all()) or o.max() <= 0 or c.max() <= 0:
        return None
    return float(o.max()), float(c.max())


def _sweep(rep: Page, table: pd.DataFrame, res: Any = None) -> None:
    rep.h("Gain sweep: tracking against chattering of each gain set")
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
    point = _logged_point(table, res, obj_m, chat_m)
    if point is None:
        rep.p("The logged run is not on this plot: its own "
              f"{obj_m or 'objective'} and {chat_m or 'chattering index'} are not known here "
              "(no replay gave the log's own row, or u was not logged).")
    else:
        data.append({"type": "scatter", "mode": "markers", "x": [round(point[0], 6)],
                     "y": [round(point[1], 4)], "name": "logged run",
                     "marker": {"color": COLORS["logged"], "size": 12, "symbol": "star"}})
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
        obj_label = (f"log10 of {obj_m} [{METRIC_UNITS.get(obj_m, '–')}]" if obj_m
                     else "log10 of the objective")
        dims.append({"label": esc(obj_label), "values": np.round(obj, 4).tolist()})
        # the axes keep the left 80 % of the width, the colour bar the rest: the last axis'
        # tick labels and the bar never share pixels
        rep.fig([{"type": "parcoords", "domain": {"x": [0.0, 0.8], "y": [0.0, 1.0]},
                  "line": {"color": np.round(obj, 4).tolist(), "colorscale": "Viridis",
                           "showscale": True,
                           "colorbar": {"title": {"text": esc(obj_label), "side": "right"},
                                        "x": 0.9, "xanchor": "left", "thickness": 16}},
                  "dimensions": dims}], {"height": 420,
                                         "margin": {"l": 60, "r": 40, "t": 60, "b": 30}},
                fid="fig-sweep-gains")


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
    overview(rep, an)
    _setup(rep, an)
    for note in an.notes:
        rep.p(note)
    _logged(rep, run)
    _path(rep, run, None if reference_path is None else np.asarray(reference_path, np.float64))
    res = an.result
    if res is not None:
        _replays(rep, run, res)
        _comparison(rep, run, res, an.proposed)
        if res.notes:
            rep.raw("<ul>" + "".join(f"<li>{esc(n)}</li>" for n in res.notes) + "</ul>")
    if an.fit is not None:
        _identification(rep, run, an.fit, soil)
    else:
        rep.h("Identification: the drive model fitted to this log")
        rep.p("No identification: " + (an.identify_error or "it was not asked for")
              + ".")
    if firmware is not None:
        _wheel_rate_check(rep, firmware)
    if an.sweep is not None:
        _sweep(rep, an.sweep.table, res)
    elif sweep is not None:
        table_ = sweep if isinstance(sweep, pd.DataFrame) else _read_sweep(Path(sweep))
        _sweep(rep, table_, res)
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


