"""The pieces every page of trackan shares: the self-contained HTML page (plotly.js and the
figure data embedded, gzip-compressed and base64-encoded, unpacked by the browser's own
``DecompressionStream``; no request), escaped text, tables with captions and units, figure
traces reduced for display (minimum and maximum per bucket, so spikes stay visible)."""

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

__all__ = [
    "COLORS",
    "DISPLAY_POINTS",
    "METRIC_LABELS",
    "METRIC_UNITS",
    "Page",
    "esc",
    "html_table",
    "kv",
    "minmax_downsample",
    "num",
    "stack_layout",
    "trace",
]


DISPLAY_POINTS = 3000  # per trace, after min/max bucketing
COLORS = {"logged": "#444444", "aitsm": "#d62728", "smc": "#1f77b4", "pid": "#2ca02c",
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


def esc(text: Any) -> str:
    """Text for the page: cleaned (control characters escaped, long texts cut), then
    HTML-escaped."""
    return html.escape(clean(text), quote=True)


def num(v: Any, fmt: str = ".4g") -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "–"
    if isinstance(v, bool | np.bool_):
        return "yes" if v else "no"
    if isinstance(v, (int, float, np.floating, np.integer)):
        return format(float(v), fmt)
    return esc(v)


#: Column headers of metric columns: the metric and its unit (trackan.metrics).
METRIC_LABELS = {"rmse": "RMSE [rad/s]", "maxe": "MAXE [rad/s]", "iae": "IAE [rad]",
                 "energy": "energy ∫u²dt [V²·s]", "tv_rate": "tv_rate [V/s]",
                 "hf_share": "hf_share [–]", "reversal_rate": "reversal_rate [1/s]",
                 "saturated_share": "saturated_share [–]",
                 "projection_share": "projection_share [–]", "diverged_at": "diverged at [s]"}
METRIC_UNITS = {"rmse": "rad/s", "maxe": "rad/s", "iae": "rad", "energy": "V²·s",
                 "tv_rate": "V/s", "hf_share": "–", "reversal_rate": "1/s",
                 "saturated_share": "–", "projection_share": "–"}


def html_table(df: pd.DataFrame, cls: str = "", caption: str | None = None,
           labels: Mapping[str, str] | None = None) -> str:
    """An HTML table with a header row (column names through ``labels``, else
    `METRIC_LABELS`) and, when given, a caption."""
    lab = {**METRIC_LABELS, **(labels or {})}
    head = "".join(f"<th>{esc(lab.get(str(c), c))}</th>" for c in df.columns)
    rows = "".join("<tr>" + "".join(f"<td>{num(v)}</td>" for v in r) + "</tr>"
                   for r in df.itertuples(index=False))
    cap = f"<caption>{esc(caption)}</caption>" if caption else ""
    return (f'<table class="{cls}">{cap}<thead><tr>{head}</tr></thead><tbody>{rows}</tbody>'
            "</table>")


def kv(rows: Sequence[tuple[str, Any]], caption: str | None = None,
        header: tuple[str, str] = ("item", "value")) -> str:
    """A two-column table of labelled values, with a header row."""
    cap = f"<caption>{esc(caption)}</caption>" if caption else ""
    body = "".join(f"<tr><th>{esc(k)}</th><td>{esc(v)}</td></tr>" for k, v in rows)
    return (f'<table class="kv">{cap}<thead><tr><th>{esc(header[0])}</th>'
            f"<th>{esc(header[1])}</th></tr></thead><tbody>{body}</tbody></table>")


def trace(x: np.ndarray, y: np.ndarray, name: str, color: str, *, dash: str | None = None,
           axis: int = 1, legend: bool = True, group: str | None = None, width: float = 1.2,
           opacity: float = 1.0) -> dict[str, Any]:
    tx, ty = minmax_downsample(np.asarray(x, np.float64), np.asarray(y, np.float64))
    ty = np.where(np.isfinite(ty), ty, np.nan)
    return {"type": "scattergl" if tx.size > 2000 else "scatter", "mode": "lines",
            "x": np.round(tx, 4).tolist(),
            "y": [None if not math.isfinite(v) else float(f"{v:.5g}") for v in ty],
            "name": esc(name), "opacity": opacity,
            "line": {"color": color, "width": width, **({"dash": dash} if dash else {})},
            "xaxis": "x" if axis == 1 else f"x{axis}", "yaxis": "y" if axis == 1 else f"y{axis}",
            "showlegend": legend, "legendgroup": group or esc(name)}


def stack_layout(titles: Sequence[str], height_each: int = 180) -> dict[str, Any]:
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
        lay[f"yaxis{k}"] = {"domain": [top - h, top], "title": {"text": esc(title)},
                            "anchor": f"x{k}"}
        lay[f"xaxis{k}"] = {"anchor": f"y{k}", "matches": "x" if i else None,
                            "showticklabels": i == n - 1,
                            **({"title": {"text": "t [s]"}} if i == n - 1 else {})}
        if i == 0:
            lay["xaxis"].pop("matches")
    return lay


class Page:
    def __init__(self, title: str) -> None:
        self.title = title
        self.sections: list[str] = []
        self.figs: list[tuple[str, dict[str, Any]]] = []

    def h(self, text: str) -> None:
        self.sections.append(f"<h2>{esc(text)}</h2>")

    def p(self, text: str) -> None:
        self.sections.append(f"<p>{esc(text)}</p>")

    def raw(self, markup: str) -> None:
        self.sections.append(markup)

    def fig(self, data: list[dict[str, Any]], layout: dict[str, Any], linked: bool = False,
            fid: str | None = None) -> None:
        fid = fid or f"fig{len(self.figs)}"
        self.figs.append((fid, {"data": data, "layout": layout, "linked": linked}))
        self.sections.append(f'<div class="fig" id="{fid}"></div>')

    def render(self) -> str:
        import plotly  # lazy: plotly only for a page

        js_path = Path(plotly.__file__).parent / "package_data" / "plotly.min.js"
        lib = base64.b64encode(gzip.compress(js_path.read_bytes(), 9)).decode()
        figs = base64.b64encode(gzip.compress(json.dumps(
            {fid: f for fid, f in self.figs}, separators=(",", ":"), allow_nan=False
        ).encode(), 9)).decode()
        body = "\n".join(self.sections)
        return _PAGE.format(title=esc(self.title), body=body, lib=lib, figs=figs,
                            version=esc(plotly.__version__))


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
table.kv td, table.kv th, table.text td {{ text-align: left; }}
p.verdict {{ font-size: 1.1em; margin: 0.4em 0; }} h1 {{ font-size: 1.6em; margin: 0.2em 0; }}
h2 {{ margin: 0.8em 0 0.4em; }}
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
