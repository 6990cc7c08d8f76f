"""The one rule for signals resampled from sources too slow to show a drive's dynamics, shared
by the drive fit (`trackan.identify.drive`) and the coupled fit (`trackan.identify.coupled`).

A run read from a log records each signal's median source interval
(`trackan.run.ImportReport.source_intervals`). When ω or u of a side comes from a source whose
interval is longer than `SLOW_SOURCE_SHARE` of the drive's time constant m/n (fewer than two
source samples per time constant), what the run holds between the samples is the alignment's
interpolation or hold, not the drive's response: the inertia m (and what rests on it, such as
m_eff) is not determined, whatever its interval says. n and the loads rest on the steady state
and are judged as usual. A run without the record (simulated, built in memory) is not judged.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

from trackan.run import FieldRun

__all__ = ["SLOW_SOURCE_SHARE", "VERDICT", "slow_source"]

#: a source interval longer than this share of m/n hides the drive's fast dynamics
SLOW_SOURCE_SHARE = 0.5
#: the verdict of a fit that would be ``"ok"`` but for a slow source
VERDICT = "slow-source"


def slow_source(run: FieldRun, sides: Sequence[str], m: float, n: float) -> str | None:
    """Why m is not determined for ``sides`` (a note), or None when every ω and u of them is
    fast enough for the time constant ``m / n`` (the fit's estimate; a non-positive one counts
    as too short to see)."""
    rep = run.meta.import_report
    slow = [(iv, sig) for s in sides for sig in (f"{s}.omega", f"{s}.u")
            if (iv := rep.source_interval(sig)) is not None and iv > run.dt * (1 + 1e-6)]
    if not slow:
        return None
    iv, sig = max(slow)
    tau = m / n if m > 0 and n > 0 else math.nan
    if iv <= SLOW_SOURCE_SHARE * tau:  # False for NaN: no time constant, nothing to trust
        return None
    about = (f"the drive's time constant m/n ≈ {tau * 1e3:.3g} ms (this fit's estimate)"
             if math.isfinite(tau) else "the drive's time constant (this fit has none)")
    return (f"m not determined: {sig} comes from a source at {1 / iv:.3g} Hz (median interval "
            f"{iv * 1e3:.4g} ms), longer than {SLOW_SOURCE_SHARE:g} × {about}; between its "
            f"samples the run holds the alignment's interpolation at {1 / run.dt:.4g} Hz, not "
            "the drive's response, so the inertia m is not seen (n and the load rest on the "
            "steady state)")
