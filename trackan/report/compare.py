"""The HTML of a `trackan.analysis.compare.Comparison`: a section of trackan's self-contained
report page.

`compare_section(rep, comparison)` adds to a report page (`trackan.report.page`'s page builder): the
runs (controller, where its gains came from, status), Table 2 across runs (measured values per
side and criterion, one column per run, with the improvement over the baseline run), the
prediction audit (measured, predicted, relative errors and, where the replay gives intervals,
whether the measured value is inside), the ranking agreement, and one figure per side of
measured vs predicted RMSE. `build_compare_report(comparison, out)` renders a page holding that
section alone. Every text is cleaned and escaped as in `trackan.report.page`; the page is offline.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from trackan._atomic import atomic_write_text
from trackan.report._html import COLORS, Page, esc, html_table
from trackan.run import SIDES

__all__ = ["build_compare_report", "compare_section"]

_AUDIT_LABELS = {"from_run": "from log", "run": "run", "measured_rmse": "measured RMSE [rad/s]",
                 "predicted_rmse": "predicted RMSE [rad/s]", "rmse_err": "RMSE error [%]",
                 "measured_maxe": "measured MAXE [rad/s]",
                 "predicted_maxe": "predicted MAXE [rad/s]", "maxe_err": "MAXE error [%]",
                 "measured_tv_rate": "measured tv_rate [V/s]",
                 "predicted_tv_rate": "predicted tv_rate [V/s]",
                 "tv_rate_err": "tv_rate error [%]", "rmse_inside": "RMSE in 90 % interval",
                 "maxe_inside": "MAXE in 90 % interval",
                 "tv_rate_inside": "tv_rate in 90 % interval", "plant_source": "plant"}


def _pct(v: Any) -> Any:
    return None if v is None or (isinstance(v, float) and not math.isfinite(v)) else 100 * v


def compare_section(rep: Page, cmp: Any) -> None:
    """Add the comparison's tables and figures to the page ``rep`` (module docstring)."""
    rep.h("Field runs compared")
    runs = cmp.runs_table()[["name", "controller", "controller_source", "status", "duration_s"]]
    rep.raw(html_table(runs, labels={"name": "run",
                                     "controller_source": "controller and gains from",
                                     "duration_s": "duration [s]"},
                   caption="the runs: logged controller, where it was found, and status"))
    wide = cmp.table2(wide=True)
    if len(wide):
        t2 = wide.reset_index()
        labels = {c: f"improvement of {c[len('improvement_pct '):]} over {cmp.baseline} [%]"
                  for c in t2.columns if str(c).startswith("improvement_pct ")}
        labels.update({r.name: f"{r.name} ({r.controller or 'controller unknown'})"
                       for r in cmp.runs})
        rep.raw(html_table(t2, labels=labels, caption=(
            f"Table 2 across runs: each run's measured metrics per side; improvement = "
            f"(baseline − run) / baseline, baseline {cmp.baseline}, positive when the run "
            "does better")))
    aud = cmp.audit()
    if len(aud):
        show = aud[["from_run", "run", "side", "controller", "status", "plant_source",
                    "measured_rmse", "predicted_rmse", "rmse_err", "measured_maxe",
                    "predicted_maxe", "maxe_err", "measured_tv_rate", "predicted_tv_rate",
                    "tv_rate_err"]].copy()
        for m in ("rmse", "maxe", "tv_rate"):
            show[f"{m}_err"] = [_pct(v) for v in show[f"{m}_err"]]
        for m in ("rmse", "maxe", "tv_rate"):
            if aud[f"{m}_inside"].notna().any():
                show[f"{m}_inside"] = aud[f"{m}_inside"]
        rep.raw(html_table(show, labels=_AUDIT_LABELS, caption=(
            "prediction audit: from each log, the replay of each run's controller with that "
            "run's gains, against the run's measured metrics; error = (predicted − measured) "
            "/ measured; self = the logged controller replayed on its own log; other "
            "references = not a prediction (the replay runs the log's references)")))
    rk = cmp.ranking()
    if len(rk):
        rep.raw(html_table(rk, labels={"from_run": "from log", "by": "ranked by",
                                   "measured": "measured order (best first)",
                                   "predicted": "predicted order (best first)"},
                       caption="ranking of the controllers: measured vs predicted from each "
                               "log, per side"))
    if cmp.notes:
        rep.raw("<ul>" + "".join(f"<li>{esc(n)}</li>" for n in cmp.notes) + "</ul>")
    _figure(rep, cmp)


def _figure(rep: Page, cmp: Any) -> None:
    """Per side: each run's measured RMSE (bars) and its predictions from every log
    (markers)."""
    aud = cmp.audit()
    ok = aud[aud["status"].isin(["prediction", "self"])]
    measured = [r for r in cmp.runs if r.measured is not None]
    if not measured:
        return
    data: list[dict[str, Any]] = []
    for k, side in enumerate(SIDES):
        axis = "" if k == 0 else str(k + 1)
        xs = [r.name for r in measured if side in r.measured.index]
        data.append({"type": "bar", "name": esc(f"measured ({side})"),
                     "x": [esc(x) for x in xs],
                     "y": [float(cmp.run(x).measured.loc[side, "rmse"]) for x in xs],
                     "marker": {"color": "#bbbbbb"}, "xaxis": f"x{axis}",
                     "yaxis": f"y{axis}", "showlegend": k == 0, "legendgroup": "measured"})
        for src in dict.fromkeys(ok["from_run"]):
            sub = ok[(ok["from_run"] == src) & (ok["side"] == side)]
            if sub.empty:
                continue
            ctrl = cmp.run(src).controller
            data.append({"type": "scatter", "mode": "markers",
                         "name": esc(f"predicted from {src}"), "x": [esc(x) for x in sub["run"]],
                         "y": [None if not math.isfinite(v) else float(v)
                               for v in sub["predicted_rmse"].astype(float)],
                         "marker": {"size": 10, "color": COLORS.get(ctrl or "", "#9467bd")},
                         "xaxis": f"x{axis}", "yaxis": f"y{axis}", "showlegend": k == 0,
                         "legendgroup": esc(src)})
    layout = {"height": 420, "grid": {"rows": 1, "columns": 2, "pattern": "independent"},
              "margin": {"l": 60, "r": 20, "t": 40, "b": 80}, "barmode": "group",
              "yaxis": {"title": {"text": "RMSE [rad/s] (left)"}},
              "yaxis2": {"title": {"text": "RMSE [rad/s] (right)"}},
              "legend": {"orientation": "h", "y": 1.12, "x": 0}}
    rep.fig(data, layout)


def build_compare_report(cmp: Any, out: str | Path | None = None, *, title: str | None = None
                         ) -> str:
    """A page holding `compare_section` alone; written to ``out`` when given. Returns the
    HTML."""
    rep = Page(title or f"trackan compare: {len(cmp.runs)} runs")
    compare_section(rep, cmp)
    text = rep.render()
    if out is not None:

        atomic_write_text(out, text)
    return text
