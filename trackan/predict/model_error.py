"""The model-error term of the prediction intervals (term 3 of `trackan.predict.intervals`):
how much a controller's metrics move when the residual the model leaves is read two ways."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any, cast

import numpy as np
from scipy.signal import savgol_filter

from trackan.engine import replay
from trackan.errors import IdentificationError, ReplayError
from trackan.identify._states import logged_states
from trackan.model.drive import SG_ORDER, SG_WINDOW_S, invert_load, sg_window_samples
from trackan.model.plant import invert
from trackan.predict.intervals import INTERVAL_METRICS, _measured
from trackan.predict.sensors import Sensors
from trackan.run import SIDES, FieldRun

__all__ = ["MODEL_TERM_DRAWS", "model_error_term"]

#: realisations of the sensor noise the model-error term averages over
MODEL_TERM_DRAWS = 4


def model_error_term(run: FieldRun, controllers: Sequence[str], used: Mapping[str, Any],
                     point: Any, kw: Mapping[str, Any], sensors: Sensors
                     ) -> tuple[dict[tuple[str, str], dict[str, float]] | None, list[str]]:
    """The model-error term of the intervals on the coupled plant and on the one-track
    fallback's (``point`` a side → drive mapping) (term 3 of `trackan.predict.intervals`),
    (controller, side) → metric → δ_m = |log(exact / split)|.

    The replay re-applies the residual the model leaves, and part of it is fast. The model's
    reading of that fast part is the sensors' noise: for a linear loop, noise inverted into
    the residual reaches any controller as the noise itself would (`_noise_free`). Read that way,
    the residual's slow part (Savitzky–Golay over `trackan.model.drive.SG_WINDOW_S`, as the
    one-track load) plus a fresh realisation of the noise the log's sensors show
    (`trackan.identify.sensor`: σ_tot per track) on what the controller sees must give each
    controller the metrics the exact residual gives, up to the noise's chance. Where the two
    readings disagree, the fast part holds something else — what the model gets wrong at the
    frequencies the logged controller drove at (a dead time that is not one, a thrust the slip
    does not follow), or a load faster than the window — and the log cannot say which reading
    is right: the disagreement is the term, per controller (a PID's tv_rate answers to that fast
    part, an SMC's hardly). For the logged controller it is its own replay against its log.
    Mean over `MODEL_TERM_DRAWS` noise realisations, whose spread — how much the metric of
    the next log moves with its own noise, which one replay cannot show — adds in quadrature
    (the split replays score ω as measured: plus the noise they add). A smooth log says
    little of a chattering controller's fast dynamics: that part is the dead time's interval
    (`calibrate_lag`, widened where the instruments disagree). Returns the term (None when it
    cannot be formed) and the notes saying how it came out."""
    notes: list[str] = []
    if kw.get("noise") is not None or kw.get("rate_hz") is not None:
        notes.append("no model-error term: the replays add a noise or a clock of their own "
                         "(--noise, --rate)")
        return None, notes
    controllers = tuple(controllers)
    opts = {k: v for k, v in kw.items() if k not in ("noise", "seed", "disturbance")}
    window = opts.get("window")
    try:
        sig = sensors.sigmas()
        size = len(run.data)
        n = sg_window_samples(run.dt, SG_WINDOW_S, SG_ORDER)
        if size < n:
            notes.append(f"no model-error term: the log has {size} samples, fewer "
                             f"than the load's {n}-sample window")
            return None, notes
        if isinstance(point, Mapping):  # one track: each drive's residual alone
            D = np.stack([invert_load(run.side(s, "omega"), run.side(s, "u"), run.dt,
                                      point[s]) for s in SIDES], axis=1)
        else:
            X, U = logged_states(run)
            D, _ = invert(X, U, point, run.dt)
        slow = savgol_filter(D, n, SG_ORDER, axis=0, mode="interp")
        dist = {"left": slow[:, 0], "right": slow[:, 1]}
        if D.shape[1] == 4:
            dist |= {"R": slow[:, 2], "Mz": slow[:, 3]}
        exact = replay(run, controllers=controllers, gains=dict(used), plant=point,
                       logged=False, disturbance="exact", **opts)
        ex = exact.metrics
        got: dict[tuple[str, str, str], list[float]] = {}
        split_verdicts: dict[tuple[str, str], set[str]] = {}
        for r in range(MODEL_TERM_DRAWS):
            noise = {s: sig[s] * np.random.default_rng([4099, r, i]).standard_normal(size)
                     for i, s in enumerate(SIDES)}
            res = replay(run, controllers=controllers, gains=dict(used), plant=point,
                         disturbance=dist, noise=noise, logged=False, **opts)
            for c in controllers:
                for s in SIDES:
                    split_verdicts.setdefault((c, s), set()).add(
                        str(res.metrics.loc[(c, s), "verdict"]))
                    # the exact replay's plant ω carries the log's noise (inverted into the
                    # residual); here the noise is the controller's only: score ω as measured
                    tr = res.trace(c, s)
                    w = tr["omega"].to_numpy(np.float64) + noise[s][:len(tr)]
                    mm = _measured(tr.index.to_numpy(np.float64),
                                   tr["omega_ref"].to_numpy(np.float64), w,
                                   tr["u"].to_numpy(np.float64), res.dt, window)
                    for k in INTERVAL_METRICS:
                        got.setdefault((c, s, k), []).append(float(mm[k]))
    except (ReplayError, IdentificationError, ValueError, KeyError) as err:
        notes.append(f"no model-error term: {err}")
        return None, notes
    term: dict[tuple[str, str], dict[str, float]] = {}
    unmeasured: list[str] = []
    for c in controllers:
        for s in SIDES:
            row = term.setdefault((c, s), {})
            verdict = str(ex.loc[(c, s), "verdict"])
            if split_verdicts[(c, s)] != {verdict}:
                unmeasured.append(f"{c} {s} ({verdict} on the exact residual, "
                                  f"{'/'.join(sorted(split_verdicts[(c, s)]))} on the split)")
            for k in INTERVAL_METRICS:
                xs = np.asarray(got[(c, s, k)])
                split = float(np.mean(xs))
                full = float(cast(float, ex.loc[(c, s), k]))
                ok = (split > 0 and full > 0 and math.isfinite(split) and math.isfinite(full)
                      and bool(np.all(xs > 0)))
                # and the next log's own noise: the metric's spread over the realisations
                # (in log units), which the exact replay, one realisation, does not show
                spread = float(np.std(np.log(xs), ddof=1)) if ok and xs.size > 1 else 0.0
                row[k] = math.hypot(math.log(full / split), spread) if ok else 0.0
    worst = max((v, c, s, k) for (c, s), d in term.items() for k, v in d.items())
    notes.append("model-error term: each controller on the residual's slow part with a "
                     "fresh sensor noise, against the exact residual; largest |log ratio| "
                     f"{worst[0]:.3f} ({worst[1]} {worst[2]} {worst[3]})")
    if unmeasured:
        notes.append("model-error term: the two readings of the residual end differently "
                         f"for {'; '.join(unmeasured)}: the term there compares two regimes")
    return term, notes


