"""Issue 25, item 2: the report's first screen answers "how did my run go".

The page of a bundled sample (with a small gain sweep, so a colour bar is drawn) is checked as
HTML and figure data, and then in a real headless Chromium at 1280×800: no JS errors; the
first viewport holds the logged run's verdict per side and no heading with a paper figure
number; every plot has a trace with data; colour bars do not intersect their plot areas.
A log without voltages (no identification) still shows the logged run's own tracking.
"""

from __future__ import annotations

import base64
import gzip
import html
import json
import math
import re
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import trackan as ta
from trackan.analysis.analyse import Analysis, analyse
from trackan.analysis.sweep import Axis, Space, sweep
from trackan.report.overview import (
    Candidate,
    Tracking,
    better_sentence,
    logged_tracking,
    verdict_sentence,
)
from trackan.report.page import build_report

SAMPLES = Path(__file__).resolve().parents[1] / "data_samples"
SAMPLE = SAMPLES / "field_L_dry_sand_aitsm.parquet"  # 32 s: the fastest field sample
#: a heading that names a paper figure or table instead of what it shows
FIG_NUMBER = re.compile(r"\b(figs?|figures?|tables?)\.?\s*\d", re.IGNORECASE)
UNIT = re.compile(r"\[[^\]]+\]")


@pytest.fixture(scope="module")
def sample() -> tuple[Analysis, str]:
    run = ta.FieldRun.read_parquet(SAMPLE)
    an = analyse(run)
    table = sweep(run, "aitsm", Space("aitsm", (Axis("k1", values=(0.5, 2.0)),
                                                Axis("k2", values=(1.0, 8.0)))),
                  progress=False).table
    return an, build_report(an, sweep=table)


def _figures(page: str) -> dict[str, Any]:
    blob = re.search(r'<script id="figures" type="application/octet-stream">([^<]*)</script>',
                     page)
    assert blob is not None
    out: dict[str, Any] = json.loads(gzip.decompress(base64.b64decode(blob.group(1))))
    return out


def _text(page: str) -> str:
    """The page's text as a reader sees it (tags dropped, entities resolved)."""
    body = page.split('<script id="plotly-lib"', maxsplit=1)[0]
    return html.unescape(re.sub(r"<[^>]+>", "", body))


def test_first_screen_says_how_the_run_went_what_would_do_better_and_the_plant(
        sample: tuple[Analysis, str]) -> None:
    an, page = sample
    tracking, missing = logged_tracking(an)
    assert {t.side for t in tracking} == {"left", "right"} and missing == []
    text = _text(page)
    pos = [text.index(verdict_sentence(t)) for t in tracking]
    better = text.index("What would do better, and how sure")
    plant = text.index("The plant these figures rest on")
    made = text.index("How this report was made")
    logged_fig = page.index('id="fig-logged"')
    assert max(pos) < better < plant < made
    assert page.index("The plant these figures rest on") < logged_fig
    for t in tracking:  # the verdict is the analysis' own, said with its numbers and units
        s = verdict_sentence(t)
        assert s.startswith(f"{t.side.capitalize()} track") and "rad/s RMS" in s
        assert f"{t.rmse:.2g} rad/s" in s and f"{t.maxe:.3g} rad/s" in s
        assert t.verdict is not None and (t.verdict == "ok") == ("followed its reference" in s)
    # per side, what would do better: a named controller, its RMSE with its interval
    for side in ("left", "right"):
        m = re.search(rf'<p class="better" data-side="{side}">([^<]*)</p>', page)
        assert m is not None, side
        line = html.unescape(m.group(1))
        assert "RMSE" in line and "rad/s" in line and "90 % interval" in line, line
        assert "verdict: " in line
    # the plant: m, n per side with units and whether the log determines each
    for head in ("m [V·s²/rad]", "n [V·s/rad]", "m determined by the log",
                 "n determined by the log", "dead time [ms]"):
        assert head in text, head
    assert "no metrics" not in text


def test_headings_are_plain_and_every_axis_has_a_unit(sample: tuple[Analysis, str]) -> None:
    _an, page = sample
    heads = [html.unescape(h) for h in re.findall(r"<h[12]>([^<]*)</h[12]>", page)]
    assert heads and not [h for h in heads if FIG_NUMBER.search(h)], heads
    for fid, fig in _figures(page).items():
        lay = fig["layout"]
        for key, ax in lay.items():
            if not re.fullmatch(r"[xy]axis\d*", key) or not isinstance(ax, dict):
                continue
            shown = ax.get("showticklabels", True)
            title = (ax.get("title") or {}).get("text", "")
            if shown:
                assert UNIT.search(title), (fid, key, title)
            assert not FIG_NUMBER.search(title), (fid, key, title)
        for tr in fig["data"]:
            cb = tr.get("line", {}).get("colorbar") or tr.get("marker", {}).get("colorbar")
            if cb:
                assert UNIT.search(cb["title"]["text"]), (fid, cb)


def _finite(v: Any) -> bool:
    return isinstance(v, int | float) and math.isfinite(v)


def test_no_flat_or_empty_panel_and_the_log_in_every_comparison(
        sample: tuple[Analysis, str]) -> None:
    an, page = sample
    figs = _figures(page)
    assert figs
    for fid, fig in figs.items():
        data = fig["data"]
        assert data, fid
        by_axis: dict[str, list[list[float]]] = {}
        for tr in data:
            if tr["type"] == "parcoords":
                assert all(d["values"] for d in tr["dimensions"]), fid
                continue
            ys = [float(v) for v in tr["y"] if _finite(v)]
            assert ys, (fid, tr.get("name"))
            by_axis.setdefault(tr.get("yaxis", "y"), []).append(ys)
        for axis, series in by_axis.items():  # a panel where every trace is one value: flat
            spread = max(max(y) - min(y) for y in series)
            assert spread > 0, (fid, axis)
    # AITSM's D̂0, D̂1 stay at 0 on this sample: said in a line, not drawn flat
    res = an.result
    assert res is not None
    d0 = res.trace("aitsm", "left")["d0_hat"].to_numpy()
    if np.ptp(d0) == 0:
        text = _text(page)
        assert "D̂0 and D̂1 stay constant on the left track" in text
        titles = [ax["title"]["text"] for ax in figs["fig-replay-left"]["layout"].values()
                  if isinstance(ax, dict) and "title" in ax]
        assert not [t for t in titles if "D̂" in t], titles
    # the logged run is in every comparison plot: replays, spectrum, sweep
    for fid in ("fig-replay-left", "fig-replay-right"):
        assert any(tr["name"] == "logged" for tr in figs[fid]["data"]), fid
    spectrum = next(f for f in figs.values()
                    if "PSD" in f["layout"].get("yaxis", {}).get("title", {}).get("text", ""))
    names = {tr["name"] for tr in spectrum["data"]}
    assert {"logged left", "logged right"} <= names, names
    scatter = next(f for f in figs.values() if f["data"][0].get("name") == "gain sets")
    assert any(tr["name"] == "logged run" for tr in scatter["data"])


def test_without_voltages_the_logged_runs_tracking_is_still_shown() -> None:
    """A log with ω and ω_ref but no u (a bag without voltages): no identification, yet the
    logged run's tracking is on the first screen; with nothing replayed it is measured by the
    page itself, without a verdict."""
    run = ta.FieldRun.read_parquet(SAMPLE)
    bare = ta.FieldRun.from_frame(run.data.drop(columns=["left.u", "right.u"]), meta=run.meta)
    for controllers in (("aitsm", "smc", "pid"), ()):
        an = analyse(bare, controllers=controllers)
        text = _text(build_report(an))
        assert "no metrics" not in text
        assert "No identification:" in text
        first = text[text.index("How the run went"):text.index("How this report was made")]
        for side in ("Left", "Right"):
            assert re.search(rf"{side} track\D*[\d.]+ rad/s RMS \(largest error [\d.]+ "
                             r"rad/s\)", first), first
        if controllers:
            assert "chattering not judged (the log has no voltage u)" in first
            assert "no chattering" not in first
            # replays on the nominal drive are marked and give no advice
            assert "No prediction for this robot" in first and "predicted to track" not in first
        else:
            assert "no verdict was formed" in first and "measured here" in first
            assert "No prediction:" in first


def test_sentences_say_any_verdict_as_given_and_intervals_plainly() -> None:
    t = Tracking("left", 0.031, 0.12, "nominal plant")  # a verdict this page does not know
    s = verdict_sentence(t)
    assert "verdict: nominal plant" in s and "followed" not in s and "0.031 rad/s RMS" in s
    logged = Tracking("left", 0.1, 0.3, "ok", 0.01, 5.0, 0.0)
    cut = Candidate("aitsm", "left", 0.06, 0.045, 0.075, 0.2, 0.15, 0.25, "plant not determined",
                    0.0, "")
    line = better_sentence("left", logged, [cut], "90 % interval", "none")
    assert "AITSM would cut RMSE by about 40 % (90 % interval 25–55 %)" in line
    assert "verdict: plant not determined" in line
    wide = Candidate("pid", "left", 0.09, 0.05, 0.2, 0.2, 0.15, 0.25, "ok", 0.25, "")
    line = better_sentence("left", logged, [wide], "90 % interval", "none")
    assert "cannot say that it would do better" in line and "25 % of the plant draws" in line
    worse = Candidate("smc", "left", 0.2, 0.15, 0.3, 0.4, 0.3, 0.5, "chattering", 0.0, "")
    assert "none of the replayed controllers (SMC)" in better_sentence(
        "left", logged, [worse], "90 % interval", "none")


# -- in a real browser ------------------------------------------------------------------------

_GEOMETRY = """() => [...document.querySelectorAll('.fig')].map(f => {
  const box = el => { const r = el.getBoundingClientRect();
                      return [r.left, r.top, r.right, r.bottom]; };
  const finite = a => Array.isArray(a) && a.some(v => typeof v === 'number' && isFinite(v));
  const drawn = (f._fullData || []).filter(t => t.visible !== false && (
    finite(t.y) || (t.dimensions || []).some(d => finite(d.values))));
  return {id: f.id, traces: drawn.length,
          colorbars: [...f.querySelectorAll('g.colorbar')].map(box),
          plots: [...f.querySelectorAll('.nsewdrag, g.parcoords')].map(box)};
})"""

_TITLES = """() => [...document.querySelectorAll(
    'h1, h2, caption, .gtitle, .infolayer text[class$="title"], .axis-title')].map(e => {
  const r = e.getBoundingClientRect();
  return {text: e.textContent, top: r.top, bottom: r.bottom}; })"""


@pytest.fixture
def browser() -> str:
    """The headless browser's executable; the test skips, before any analysis, without one."""
    exe = (shutil.which("chromium") or shutil.which("chromium-browser")
           or shutil.which("google-chrome"))
    if exe is None:
        pytest.skip("no headless browser on this machine: install Debian's chromium "
                    "(apt-get install chromium) to check the report in one")
    return exe


def _overlap(a: list[float], b: list[float]) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def test_first_screen_in_headless_chromium(browser: str, sample: tuple[Analysis, str],
                                           tmp_path: Path) -> None:
    from PIL import Image
    from playwright.sync_api import sync_playwright

    an, page = sample
    out = tmp_path / "report.html"
    out.write_text(page, encoding="utf-8")
    tracking, _ = logged_tracking(an)
    errors: list[str] = []
    with sync_playwright() as p:
        chromium = p.chromium.launch(executable_path=browser, args=["--no-sandbox"])
        tab = chromium.new_page(viewport={"width": 1280, "height": 800})
        tab.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        tab.on("pageerror", lambda e: errors.append(str(e)))
        tab.goto(out.resolve().as_uri())
        tab.wait_for_selector("body[data-ready='1']", timeout=90_000)
        tab.evaluate("() => window.scrollTo(0, 0)")
        verdicts = tab.evaluate(
            "() => [...document.querySelectorAll('p.verdict[data-side]')].map(e => {"
            " const r = e.getBoundingClientRect();"
            " return {side: e.dataset.side, text: e.textContent, top: r.top, bottom: r.bottom};"
            "})")
        titles = tab.evaluate(_TITLES)
        figs = tab.evaluate(_GEOMETRY)
        shot = tmp_path / "first-screen.png"
        tab.screenshot(path=str(shot))
        chromium.close()
    assert errors == [], errors
    # the first viewport: the verdict of each side, whole, and no figure-number heading
    by_side = {v["side"]: v for v in verdicts}
    for t in tracking:
        v = by_side[t.side]
        assert v["text"] == verdict_sentence(t)
        assert v["top"] >= 0 and v["bottom"] <= 800, v
    first = [t["text"] for t in titles if t["bottom"] > 0 and t["top"] < 800]
    assert first and not [t for t in first if FIG_NUMBER.search(t)], first
    assert not [t["text"] for t in titles if FIG_NUMBER.search(t["text"])]
    # every plot has a trace with data; no colour bar covers its plot
    assert len(figs) >= 6
    for f in figs:
        assert f["traces"] > 0, f
        for cb in f["colorbars"]:
            for area in f["plots"]:
                assert not _overlap(cb, area), (f["id"], cb, area)
    assert any(f["colorbars"] for f in figs)  # the sweep's gains view has one: checked
    img = np.asarray(Image.open(shot).convert("L"), dtype=np.float64)
    assert img.shape == (800, 1280) and img.std() > 10  # text drawn, not a blank page
