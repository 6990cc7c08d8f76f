"""The first screen of a run's report: how the run went, what would do better and how sure
that is, and the plant it rests on, said in plain words with units on every number.

`overview(rep, an)` adds, in this order:

1. **the logged run's tracking per side**: RMSE and MAXE [rad/s] and a sentence built from
   the verdict the analysis gives (``ok`` reads "followed its reference within …; no
   chattering"; a verdict this page does not know is shown as it is, never taken for
   ``ok``). When the replay gave no row of the log's own (no replay ran), RMSE and MAXE are
   measured here from the logged ω and ω_ref (`trackan.metrics`), without a verdict;
2. **what would do better, and how sure**: per side, the replayed controller with the lowest
   predicted RMSE against the logged RMSE, with the prediction's interval said as a range of
   the change ("AITSM would cut RMSE by about 40 % (90 % interval 25–55 %)"), then every
   replayed row with its intervals, verdict and share of plant draws that ran away;
3. **the plant**: m and n per side with units and whether the log determines each (the
   analysis' own status: the coupled fit's, the one-track fallback's, or the drive fit's),
   and what the results rest on that the log did not determine (``Analysis.not_from_log``,
   when the analysis gives it).

It renders what the Analysis holds; it reads no log file and replays nothing.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from trackan.metrics import maxe, rmse, window_slice
from trackan.report._html import Page, esc, html_table
from trackan.run import SIDES, FieldRun

__all__ = ["Candidate", "Tracking", "candidates", "logged_tracking", "overview",
           "plant_rows", "verdict_sentence"]

#: the name of the log's own rows in a replay's metrics (`trackan.engine` puts them first)
LOGGED = "logged"


def _g(v: float, digits: int = 3) -> str:
    """A number to ``digits`` significant digits (no exponent for everyday sizes)."""
    if not math.isfinite(v):
        return "–"
    return f"{v:.{digits}g}"


def _pct(v: float) -> str:
    """A percentage [%] without an exponent: whole percents from 10 up, else 2 digits."""
    if not math.isfinite(v):
        return "–"
    return f"{v:.0f}" if abs(v) >= 10 else f"{v:.2g}"


def _fin(v: Any) -> float:
    """``v`` as a float, NaN when it is missing or not a number."""
    is_num = isinstance(v, int | float | np.number) and not isinstance(v, bool | np.bool_)
    return float(v) if is_num else math.nan


@dataclass(frozen=True)
class Tracking:
    """The logged run's tracking on one side.

    ``verdict`` is the analysis' (None when the page measured RMSE and MAXE itself);
    ``why_no_verdict`` says why there is none; u's metrics are NaN when not known."""

    side: str
    rmse: float
    maxe: float
    verdict: str | None
    hf_share: float = math.nan
    reversal_rate: float = math.nan
    saturated_share: float = math.nan
    why_no_verdict: str = ""


def _has_side(run: FieldRun, side: str) -> bool:
    cols = run.data.columns
    return f"{side}.omega" in cols and f"{side}.omega_ref" in cols


def logged_tracking(an: Any) -> tuple[list[Tracking], list[str]]:
    """The logged run's tracking per side, and one line per side that has none saying why."""
    run: FieldRun = an.run
    res = an.result
    rows: dict[str, Any] = {}
    if res is not None and LOGGED in set(res.metrics.index.get_level_values("controller")):
        rows = {str(s): r for s, r in res.metrics.xs(LOGGED, level="controller").iterrows()}
    out: list[Tracking] = []
    missing: list[str] = []
    window = None if res is None else res.window
    for s in SIDES:
        if s in rows:
            r = rows[s]
            out.append(Tracking(s, _fin(r.get("rmse")), _fin(r.get("maxe")),
                                None if r.get("verdict") is None else str(r.get("verdict")),
                                _fin(r.get("hf_share")), _fin(r.get("reversal_rate")),
                                _fin(r.get("saturated_share"))))
            continue
        if not _has_side(run, s):
            what = " and ".join(g for g, c in (("ω", f"{s}.omega"), ("ω_ref", f"{s}.omega_ref"))
                                if c not in run.data.columns)
            missing.append(f"{s.capitalize()} track: the log has no {what} of this side, so "
                           "its tracking cannot be measured.")
            continue
        sl = window_slice(run.t, window)
        e = (run.data[f"{s}.omega"].to_numpy(np.float64)
             - run.data[f"{s}.omega_ref"].to_numpy(np.float64))[sl]
        e = e[np.isfinite(e)]
        if not e.size:
            missing.append(f"{s.capitalize()} track: ω and ω_ref are never both finite, so "
                           "its tracking cannot be measured.")
            continue
        why = ("no controller was replayed" if res is None
               else "the replay gave no row of the log's own")
        out.append(Tracking(s, rmse(e), maxe(e), None,
                            why_no_verdict=f"{why}, so no verdict was formed; RMSE and MAXE "
                                           "are measured here from the logged ω and ω_ref"))
    return out, missing


def _chatter_clause(t: Tracking) -> str:
    """What the numbers say about chattering and the voltage limit, for a verdict that rules
    both out."""
    if not math.isfinite(t.hf_share):
        return "chattering not judged (the log has no voltage u)"
    parts = [f"no chattering (high-frequency share of u {100 * t.hf_share:.2g} %, "
             f"direction reversals of u {_g(t.reversal_rate)} /s)"]
    if math.isfinite(t.saturated_share):
        parts.append("never at the voltage limit" if t.saturated_share == 0 else
                     f"at the voltage limit {100 * t.saturated_share:.2g} % of the time")
    return "; ".join(parts)


def verdict_sentence(t: Tracking) -> str:
    """The logged run's verdict on one side in plain words, with its numbers and units."""
    head = f"{t.side.capitalize()} track"
    err = f"{_g(t.rmse, 2)} rad/s RMS (largest error {_g(t.maxe)} rad/s)"
    v = t.verdict
    if v is None:
        return f"{head}: tracking error {err}; {t.why_no_verdict}."
    if v == "ok":
        return f"{head} followed its reference within {err}; {_chatter_clause(t)}."
    if v == "chattering":
        return (f"{head} chattered: u reversed direction {_g(t.reversal_rate)} times a second "
                f"with {100 * t.hf_share:.2g} % of its energy at high frequency; tracking error "
                f"{err}.")
    if v == "saturated":
        return (f"{head} was pinned at the voltage limit {100 * t.saturated_share:.2g} % of "
                f"the time; tracking error {err}.")
    if v == "off-track":
        return (f"{head} did not follow its reference (verdict off-track: the error is large "
                f"against the reference itself): {err}.")
    if v == "diverged":
        return f"{head} ran away (verdict diverged); tracking error {err}."
    return f"{head}: tracking error {err}; verdict: {v}."


@dataclass(frozen=True)
class Candidate:
    """One replayed controller's predicted figures on one side, with their interval (NaN
    bounds: none)."""

    controller: str
    side: str
    rmse: float
    rmse_lo: float
    rmse_hi: float
    maxe: float
    maxe_lo: float
    maxe_hi: float
    verdict: str
    runaway: float
    note: str


def candidates(an: Any) -> list[Candidate]:
    """Every replayed (controller, side) row of the analysis, best predicted RMSE first per
    side."""
    res = an.result
    if res is None:
        return []
    met = res.metrics
    out = []
    for (c, s), r in met.iterrows():
        if c == LOGGED:
            continue
        note = r.get("interval_note")
        out.append(Candidate(str(c), str(s), _fin(r.get("rmse")), _fin(r.get("rmse_lo")),
                             _fin(r.get("rmse_hi")), _fin(r.get("maxe")),
                             _fin(r.get("maxe_lo")), _fin(r.get("maxe_hi")),
                             str(r.get("verdict")), _fin(r.get("runaway")),
                             "" if note is None or (isinstance(note, float) and math.isnan(note))
                             else str(note)))
    order = {s: i for i, s in enumerate(SIDES)}
    out.sort(key=lambda k: (order.get(k.side, 9), math.inf if math.isnan(k.rmse) else k.rmse))
    return out


def _level(an: Any) -> str:
    lev = getattr(an.prediction, "level", None) if an.prediction is not None else None
    return f"{100 * lev:.0f} % interval" if isinstance(lev, int | float) else "interval"


def _has_interval(c: Candidate) -> bool:
    return math.isfinite(c.rmse_lo) and math.isfinite(c.rmse_hi)


def _label(c: str) -> str:
    return c.upper()


def better_sentence(side: str, logged: Tracking | None, cands: Sequence[Candidate],
                    level: str, no_interval: str) -> str:
    """Per side: the replayed controller with the lowest predicted RMSE, against the logged
    run, with how sure that is and the verdict of its replay."""
    head = f"{side.capitalize()} track"
    ok = [c for c in cands if c.side == side and math.isfinite(c.rmse)]
    if not ok:
        return f"{head}: no replayed controller has a finite predicted RMSE."
    best = ok[0]
    name = _label(best.controller)
    tail = f" Its replay's verdict: {best.verdict}"
    if math.isfinite(best.runaway) and best.runaway > 0:
        tail += f"; {100 * best.runaway:.0f} % of the plant draws ran away"
    tail += "."
    sure = (f"{level} {_g(best.rmse_lo)}–{_g(best.rmse_hi)} rad/s" if _has_interval(best)
            else None)
    how = "" if sure is not None else f" How sure cannot be said: {no_interval}."
    if logged is None or not (math.isfinite(logged.rmse) and logged.rmse > 0):
        return (f"{head}: {name} is predicted to track best, RMSE {_g(best.rmse)} rad/s"
                f"{f' ({sure})' if sure else ''}; the logged run's RMSE is not known to "
                f"compare.{how}{tail}")
    base = logged.rmse
    cut = 100 * (base - best.rmse) / base
    if best.rmse >= base:
        others = ", ".join(_label(c.controller) for c in ok)
        return (f"{head}: none of the replayed controllers ({others}) is predicted to beat "
                f"the logged RMSE of {_g(base)} rad/s; the closest, {name}, at "
                f"{_g(best.rmse)} rad/s{f' ({sure})' if sure else ''}.{how}{tail}")
    if sure is None:
        return (f"{head}: {name} would cut RMSE by about {cut:.0f} %, from {_g(base)} to "
                f"{_g(best.rmse)} rad/s.{how}{tail}")
    lo_cut = 100 * (base - best.rmse_hi) / base  # the least it would cut
    hi_cut = 100 * (base - best.rmse_lo) / base  # the most
    if lo_cut > 0:
        return (f"{head}: {name} would cut RMSE by about {cut:.0f} % ({level} "
                f"{lo_cut:.0f}–{hi_cut:.0f} %), from {_g(base)} to {_g(best.rmse)} rad/s."
                f"{tail}")
    return (f"{head}: {name}'s predicted RMSE, {_g(best.rmse)} rad/s, is {cut:.0f} % below "
            f"the logged {_g(base)} rad/s, but its {level} ({_g(best.rmse_lo)}–"
            f"{_g(best.rmse_hi)} rad/s) runs from {hi_cut:.0f} % lower to {-lo_cut:.0f} % "
            f"higher, so this log cannot say that it would do better.{tail}")


def _range(lo: float, hi: float, fmt: Any = _g) -> str:
    return "–" if not (math.isfinite(lo) and math.isfinite(hi)) else f"{fmt(lo)} – {fmt(hi)}"


def _change(v: float, base: float) -> float:
    return 100 * (v - base) / base if math.isfinite(v) and base > 0 else math.nan


def _with(v: str, lo: float, hi: float, fmt: Any = _g) -> str:
    """A value with its interval in parentheses (none: the value alone)."""
    r = _range(lo, hi, fmt)
    return v if r == "–" else f"{v} ({r})"


def _candidates_table(cands: Sequence[Candidate], logged: dict[str, Tracking], level: str
                      ) -> pd.DataFrame:
    """The logged run's rows (measured: no interval), then each replayed row with its
    interval and its change against the logged RMSE."""
    rows = [{"controller": "logged (measured)", "side": t.side, "RMSE [rad/s]": _g(t.rmse),
             "RMSE vs logged [%]": "–", "MAXE [rad/s]": _g(t.maxe),
             "verdict": t.verdict if t.verdict is not None else "not formed",
             "plant draws that ran away [%]": "–"} for t in logged.values()]
    for c in cands:
        base = logged[c.side].rmse if c.side in logged else math.nan
        rows.append({
            "controller": _label(c.controller), "side": c.side,
            "RMSE [rad/s]": _with(_g(c.rmse), c.rmse_lo, c.rmse_hi),
            "RMSE vs logged [%]": _with(_pct(_change(c.rmse, base)), _change(c.rmse_lo, base),
                                        _change(c.rmse_hi, base), _pct),
            "MAXE [rad/s]": _with(_g(c.maxe), c.maxe_lo, c.maxe_hi),
            "verdict": c.verdict,
            "plant draws that ran away [%]": ("–" if not math.isfinite(c.runaway)
                                              else f"{100 * c.runaway:.0f}")})
    return pd.DataFrame(rows)


def _status(status: str | None) -> str:
    if status is None:
        return "–"
    if status == "ok":
        return "yes"
    return "no" if status == "not determined" else f"no ({status})"


def _ci(ci: Any, level: str) -> str:
    if not (isinstance(ci, tuple | list) and len(ci) == 2):
        return ""
    return f" [{_g(float(ci[0]), 4)}, {_g(float(ci[1]), 4)}] {level}"


def plant_rows(an: Any) -> pd.DataFrame:
    """Per side: m and n of the plant the replays ran on (the identified or nominal drive when
    none ran), with units, the dead time, and whether the log determines each, as the
    analysis says."""
    rows = []
    cp, cf, fast, fit = (an.coupled_plant, an.coupled_fit, an.fast_fit, an.fit)
    coupled = an.plant_model == "coupled" and cp is not None
    for s in SIDES:
        side_fit = None if fit is None else getattr(fit, "sides", {}).get(s)
        if coupled:
            p = getattr(cp, s)
            st = getattr(cf, "status", {}) if cf is not None else {}
            ci = getattr(cf, "ci", {}) if cf is not None else {}
            m_st, n_st = st.get(f"{s}.m"), st.get(f"{s}.n")
            m_text = f"{_g(p.m, 4)}{_ci(ci.get(f'{s}.m'), '90 %') if m_st == 'ok' else ''}"
            meff = getattr(cf, "m_eff", {}).get(s) if cf is not None else None
            m_det = _status(m_st) if cf is not None else "given"
            if m_st not in (None, "ok") and meff is not None:
                m_det += (f": only m + M·r_s/2 = {_g(meff[0], 4)} V·s²/rad"
                          f"{_ci(tuple(meff[1]), '90 %')} is; a stated prior splits it")
            n_text = f"{_g(p.n, 4)}{_ci(ci.get(f'{s}.n'), '90 %') if n_st == 'ok' else ''}"
            n_det = _status(n_st) if cf is not None else "given"
            src = "coupled plant, from this log" if cf is not None else "given"
        elif fast is not None and s in fast.plant:
            p = fast.plant[s]
            m_st = fast.status.get(s)
            m_text = f"{_g(p.m, 4)}{_ci(fast.m_interval.get(s), '90 %')}"
            m_det = _status(m_st)
            if m_st != "ok":
                m_det += ": drawn over a stated prior (the interval)"
            n_src = fast.n_source.get(s)
            n_text = _g(p.n, 4)
            n_det = ("yes" if n_src == "identified" and side_fit is not None
                     and side_fit.n is not None else f"no ({n_src}: trackan's TR400 drive)")
            src = "one-track plant: the inertia and dead time its controller meets, from the log"
        else:
            p = an.plant.get(s)
            if p is None:
                continue
            if an.plant_source == "given":
                m_det = n_det = "given by the caller (not estimated)"
                m_text, n_text = _g(p.m, 4), _g(p.n, 4)
                src = "given"
            elif an.plant_source == "identified" and side_fit is not None:
                m_text = f"{_g(p.m, 4)}{_ci(side_fit.ci.get('m'), '95 %')}"
                n_text = f"{_g(p.n, 4)}{_ci(side_fit.ci.get('n'), '95 %')}"
                unknown = set(getattr(side_fit, "unknown", ()))
                m_det = "no" if "m" in unknown else "yes"
                n_det = "no" if "n" in unknown else "yes"
                src = f"identified from this log (fit verdict {side_fit.verdict})"
            else:
                m_text, n_text = _g(p.m, 4), _g(p.n, 4)
                why = ("identification was not run" if fit is None and an.identify_error is None
                       else "this log could not be identified" if fit is None else
                       f"this side's fit: {side_fit.verdict}" if side_fit is not None else
                       "this side was not identified")
                m_det = n_det = f"no: trackan's nominal TR400 drive stands in ({why})"
                src = "nominal (not from this log)"
        rows.append({"side": s, "m [V·s²/rad]": m_text, "m determined by the log": m_det,
                     "n [V·s/rad]": n_text, "n determined by the log": n_det,
                     "dead time [ms]": _g(1e3 * p.lag, 3), "source": src})
    return pd.DataFrame(rows)


def _no_replay_reason(an: Any) -> str:
    cols = an.run.data.columns
    if not all(f"{s}.omega_ref" in cols for s in SIDES):
        return ("the log has no reference ω_ref of every side, so no controller can be "
                "replayed on it")
    return "no controller was asked to be replayed"


def overview(rep: Page, an: Any) -> None:
    """Add the first screen (module docstring) to ``rep``."""
    rep.h("How the run went")
    tracking, missing = logged_tracking(an)
    for t in tracking:
        rep.raw(f'<p class="verdict" data-side="{esc(t.side)}">{esc(verdict_sentence(t))}'
                "</p>")
    for line in missing:
        rep.raw(f'<p class="verdict warn">{esc(line)}</p>')
    if tracking and not candidates(an):  # else the logged rows head the predictions' table
        rep.raw(html_table(pd.DataFrame([{
            "side": t.side, "RMSE [rad/s]": _g(t.rmse, 4), "MAXE [rad/s]": _g(t.maxe, 4),
            "verdict": t.verdict if t.verdict is not None else "not formed"}
            for t in tracking]), caption="the logged run (controller: logged): tracking per "
                                         "side"))
    rep.h("What would do better, and how sure")
    cands = candidates(an)
    if not cands:
        why = (_no_replay_reason(an) if an.result is None
               else "the replay gave no row of a replayed controller")
        rep.p(f"No prediction: {why}.")
    else:
        level = _level(an)
        no_interval = ("this analysis formed no interval (it drew no plants; the notes below "
                       "say which plant it ran on)")
        logged = {t.side: t for t in tracking}
        mark = getattr(an, "mark", None)
        if mark is not None:  # replays on a plant the log does not determine: no advice
            rep.raw(f'<p class="better warn">No prediction for this robot: the replays ran on '
                    f"a plant this log does not determine ({esc(mark)}: see the plant below), "
                    "so which controller would do better cannot be said from this log. The "
                    "rows below are those replays, marked, not predictions.</p>")
        else:
            for s in SIDES:
                if any(c.side == s for c in cands):
                    rep.raw(f'<p class="better" data-side="{esc(s)}">'
                            f"{esc(better_sentence(s, logged.get(s), cands, level, no_interval))}"
                            "</p>")
        if getattr(an, "not_from_log", None):
            rep.p("These figures rest on what this log did not determine (listed under the "
                  "plant below).")
        rep.raw(html_table(_candidates_table(cands, logged, level), caption=(
            "the logged run (controller: logged), measured, then each replayed controller on "
            f"this log's references: predicted as the next log would measure it, with its "
            f"{level} in parentheses, and the change against the logged RMSE (negative: "
            "better)")))
        notes = [(c, n) for c in cands for n in (c.note,) if n]
        if notes:
            rep.raw("<details><summary>about the intervals</summary><ul>" + "".join(
                f"<li>{esc(_label(c.controller))} {esc(c.side)}: {esc(n)}</li>"
                for c, n in notes) + "</ul></details>")
    rep.h("The plant these figures rest on")
    plant = plant_rows(an)
    if len(plant):
        rep.raw(html_table(plant, cls="text", caption=(
            "per side: the drive's inertia m and damping n (u = m·dω/dt + n·ω + load), and "
            "whether this log determines them")))
    rest = list(getattr(an, "not_from_log", None) or ())
    if rest:
        rep.raw('<p class="warn">What the replayed results rest on that this log did not '
                "determine:</p><ul class=\"warn\">" + "".join(f"<li>{esc(x)}</li>" for x in rest)
                + "</ul>")
