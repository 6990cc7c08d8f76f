"""HTML reports: content, escaping, size, and a real headless Chromium that renders them."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import trackan as ta
from trackan.analysis.simulate import drive_bench_run, sample_follower
from trackan.batch.reports import build_report
from trackan.cli import app
from trackan.report.page import minmax_downsample

SAMPLES = Path(__file__).resolve().parents[1] / "data_samples"
EVIL = "/evil<script>alert(1)</script>"


def test_minmax_downsample_keeps_extremes_in_order() -> None:
    t = np.arange(100_000) * 0.01
    y = np.sin(t)
    y[54_321] = 50.0  # a spike must survive
    tx, ty = minmax_downsample(t, y, 1000)
    assert tx.size <= 1000 and np.all(np.diff(tx) > 0)
    assert ty.max() == 50.0 and ty.min() == pytest.approx(-1.0, abs=1e-3)
    short_t, _ = minmax_downsample(t[:10], y[:10], 1000)
    assert short_t.size == 10


@pytest.fixture(scope="module")
def evil_report(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A report of a real MCAP log whose signal map names a topic with a script tag."""
    d = tmp_path_factory.mktemp("rep")
    run = ta.FieldRun.read_parquet(SAMPLES / "field_L_dry_sand_aitsm.parquet")
    from trackan.io.write import write_run

    log = write_run(run, d / "run.mcap", "mcap")
    m = d / "map.toml"
    lines = [f'"{s}.{g}" = "{src}"' for s, g, src in (
        ("left", "omega", "/joint_states:velocity[left_sprocket_joint]"),
        ("right", "omega", "/joint_states:velocity[right_sprocket_joint]"),
        ("left", "u", "/motor_voltage:data[0]"), ("right", "u", "/motor_voltage:data[1]"),
        ("left", "omega_ref", "/wheel_cmd:data[0]"), ("right", "omega_ref", "/wheel_cmd:data[1]"))]
    lines.append(f'"sinkage" = "{EVIL}:data"')
    lines += ['"x" = "/odom:pose.pose.position.x"', '"y" = "/odom:pose.pose.position.y"']
    m.write_text("[signals]\n" + "\n".join(lines) + "\n")
    out = d / "report.html"
    build_report(log, out, signal_map=m, reference_path=sample_follower("L").path)
    return out


def test_log_text_is_escaped(evil_report: Path) -> None:
    text = evil_report.read_text(encoding="utf-8")
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in text
    assert "<script>alert(1)" not in text
    for part in ("Import report", "Every controller against the logged run", "Identification",
                 "Spectrum of u", "Left track: each controller replayed", "Path driven (x, y)"):
        assert part in text


def test_first_screen_states_plant_gains_and_the_logged_run(evil_report: Path) -> None:
    """The first section says which plant (identified or nominal) and gains were used and
    gives the logged run's metrics; the logged traces come before the replays; Table 2's rows
    carry side, criterion and unit; every table has a header row."""
    text = evil_report.read_text(encoding="utf-8")
    first = text.index("How the run went")
    assert first < text.index("Import report") and first < text.index("Every controller against")
    head = text[first:text.index('id="fig-logged"')]
    assert "plant, left side" in head and ("identified from this log" in head
                                           or "nominal TR400" in head)
    assert "gains, aitsm: " in head and "k1 = " in head
    assert "the logged run (controller: logged)" in head and "RMSE [rad/s]" in head
    assert text.index('id="fig-logged"') < text.index('id="fig-replay-left"')
    assert "<th>side</th><th>criterion</th><th>unit</th>" in text
    assert "improvement of aitsm vs smc [%]" in text
    assert text.count("<table") == text.count("<thead><tr><th>") > 5


def test_ten_minute_run_report_stays_under_5_mb(tmp_path: Path) -> None:
    run = drive_bench_run(600.0)
    out = tmp_path / "long.html"
    build_report(run, out)
    assert out.stat().st_size < 5e6


def _chromium() -> str:
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        pytest.skip("no chromium on this machine (.ci/run installs Debian's chromium; here it "
                    "could not be installed)")
    pytest.importorskip("playwright.sync_api", reason="playwright is in the test extras")
    return exe


def test_report_renders_in_headless_chromium_offline(evil_report: Path, tmp_path: Path) -> None:
    exe = _chromium()
    from PIL import Image
    from playwright.sync_api import sync_playwright

    errors: list[str] = []
    requests: list[str] = []
    dialogs: list[str] = []  # an alert() from the log's script tag would land here
    url = evil_report.resolve().as_uri()
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=exe, args=["--no-sandbox"])
        page = browser.new_page(viewport={"width": 1200, "height": 900})
        page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
        page.on("pageerror", lambda e: errors.append(str(e)))
        page.on("request", lambda r: requests.append(r.url))
        page.on("dialog", lambda d: (dialogs.append(d.message), d.dismiss()))
        page.goto(url)
        page.wait_for_selector("body[data-ready='1']", timeout=90_000)
        n_svg = page.eval_on_selector_all(".fig .main-svg", "els => els.length")
        status = page.text_content("#status") or ""
        first_fig = page.evaluate("() => document.querySelector('.fig').id")
        ranges = page.evaluate(
            "() => ['fig-logged', 'fig-replay-left'].map("
            "id => document.getElementById(id)._fullLayout.yaxis.range)")
        headed = page.evaluate(
            "() => [...document.querySelectorAll('table')].map("
            "t => t.querySelectorAll('thead tr th').length)")
        # linked zoom: zooming the left side's figure moves the right side's too
        page.evaluate("() => Plotly.relayout('fig-replay-left', {'xaxis.range': [5, 10]})")
        page.wait_for_function(
            "() => { const r = document.getElementById('fig-replay-right').layout.xaxis.range;"
            " return r && Math.abs(r[0] - 5) < 1e-9 && Math.abs(r[1] - 10) < 1e-9; }",
            timeout=10_000)
        page.evaluate("() => Plotly.relayout('fig-replay-left', {'xaxis.autorange': true})")
        shot = tmp_path / "shot.png"
        page.locator("#fig-replay-left").screenshot(path=str(shot))
        browser.close()
    assert errors == [], errors
    assert requests == [url], requests  # nothing but the file itself
    assert n_svg >= 5 and status.startswith("plots: ")
    assert dialogs == []
    # the first figure is the logged run; its ω axis (and the replay figure's) holds the
    # whole logged ω, and the replay figure is not stretched by saturating replays
    w = ta.FieldRun.read_parquet(SAMPLES / "field_L_dry_sand_aitsm.parquet").data
    lo, hi = float(w["left.omega"].min()), float(w["left.omega"].max())
    assert first_fig == "fig-logged"
    for r in ranges:
        assert r[0] <= lo and r[1] >= hi, (r, lo, hi)
        assert r[1] - r[0] < 3 * max(hi - lo, float(w["left.omega_ref"].max()) - lo)
    assert len(headed) > 5 and all(n >= 2 for n in headed), headed
    img = np.asarray(Image.open(shot).convert("L"), dtype=np.float64)
    assert img.std() > 10 and (img < 128).mean() > 0.005  # drawn lines, not a blank page


def test_report_cli_and_batch_index(tmp_path: Path) -> None:
    out = tmp_path / "r.html"
    r = CliRunner().invoke(app, ["report", str(SAMPLES / "field_U_dry_sand_aitsm.tlog"),
                                 "-o", str(out), "--controllers", "aitsm,smc"])
    assert r.exit_code == 0, r.output
    assert out.stat().st_size > 1e6 and "MB" in r.output
    d = tmp_path / "in"
    d.mkdir()
    shutil.copy(SAMPLES / "field_L_sandy_loam_aitsm.parquet", d)
    (d / "broken.tlog").write_bytes(b"\x00" * 100)
    b = CliRunner().invoke(app, ["batch", str(d), "-o", str(tmp_path / "out"), "--steps",
                                 "import,identify,replay,report", "--workers", "1"])
    assert b.exit_code == 1, b.output
    index = (tmp_path / "out" / "index.html").read_text(encoding="utf-8")
    assert "report.html" in index and "broken.tlog" in index
    slot = next(p for p in (tmp_path / "out" / "files").iterdir() if "sandy" in p.name)
    assert (slot / "report.html").stat().st_size > 1e6
    bad = CliRunner().invoke(app, ["report", str(tmp_path), "-o", str(tmp_path / "x.html")])
    assert bad.exit_code == 2 and "run.parquet" in bad.output


def _figures(html: str) -> dict:  # type: ignore[type-arg]
    import base64
    import gzip
    import json
    import re

    blob = re.search(r'<script id="figures" type="application/octet-stream">([^<]*)</script>',
                     html)
    assert blob is not None
    return json.loads(gzip.decompress(base64.b64decode(blob.group(1))))  # type: ignore[no-any-return]


def test_sweep_section_names_metrics_flags_ties_and_keeps_reference_rows_apart(
        tmp_path: Path) -> None:
    import pandas as pd

    from trackan.analysis.analyse import Analysis
    from trackan.analysis.sweep import Axis, Space, sweep

    run = ta.FieldRun.read_parquet(SAMPLES / "field_L_sandy_loam_aitsm.parquet")
    # k1 = 2 repeated: the best gain set (k1 = 2, k2 = 1, by 0.03 % of MAXE over k1 = 0.5 on
    # the regenerated sample) comes twice, so the best is tied
    res = sweep(run, "aitsm", Space("aitsm", (Axis("k1", values=(2.0, 2.0, 0.5)),
                                              Axis("k2", values=(1.0, 8.0)))),
                objective="maxe", chatter="hf_share", progress=False)
    path = res.to_parquet(tmp_path / "sweep.parquet")
    table = pd.read_parquet(path)
    table.attrs = {}  # an older table: the metrics are found from the per-side columns
    html = build_report(Analysis(run), sweep=table)
    assert "objective: maxe [rad/s] (worst side)" in html
    assert f"tied (same objective and chattering index) with row(s) {res.ties[0]}" in html
    figs = _figures(html)
    scatter = next(f for f in figs.values() if f["data"][0].get("name") == "gain sets")
    assert scatter["layout"]["xaxis"]["title"]["text"] == "objective: maxe [rad/s] (worst side)"
    assert scatter["layout"]["yaxis"]["title"]["text"] == (
        "chattering index: hf_share [–] (worst side)")
    par = next(f for f in figs.values() if f["data"][0]["type"] == "parcoords")
    dims = par["data"][0]["dimensions"]
    assert [d["label"] for d in dims] == ["k1", "k2", "log10 of maxe [rad/s]"]
    assert max(dims[0]["values"]) == 2.0  # the Table 1 row (k1 = 20) is not on the axes
    assert "reference rows (not swept" in html


def test_the_batch_index_summarises_each_file_and_filters(tmp_path: Path) -> None:
    """Issue 14 §10: the index is no static wall of rows: one summary row per file (how the
    run went, the best replay, the plant, the notes), then the campaign table; a filter box
    and sortable headers (inline script, offline)."""
    import pandas as pd

    from trackan.report.page import build_index

    rows = [{"file": f"/d/{f}", "side": s, "controller": c,
             "rmse": r * (1.1 if s == "right" else 1), "plant_source": "identified", "notes": ""}
            for f, base in (("a.bin", 0.1), ("b.bag", 0.2))
            for s in ("left", "right")
            for c, r in (("logged", base), ("aitsm", base / 2), ("pid", base * 2))]
    page = build_index(tmp_path, {}, pd.DataFrame(rows), []).read_text(encoding="utf-8")
    assert page.count("<tbody>") == 2 and 'id="flt"' in page and "addEventListener" in page
    files = page.split("<h2>Files</h2>")[1].split("<h2>Campaign</h2>")[0]
    assert files.count("<tr>") == 1 + 2  # header + one row per file
    assert "aitsm" in files and "0.055" in files  # the best replay at its worst side
