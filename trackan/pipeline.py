"""One orchestration: open → identify → replay → sweep, for the CLI, the reports and batches.

`analyse` runs the steps asked for on one log (or FieldRun) and returns an `Analysis` holding
what each produced; the report renders an Analysis, a batch writes one per file, the CLI
prints one. Nothing here knows about screens, result folders or schedulers.

The plant rule, in one place (`choose_plant`): a plant given by the caller is used as it is;
else the identified one when identification ran and determined m and n on both sides; else the
nominal TR400 drive. `Analysis.plant_source` says which.

The gains rule, in one place (`choose_gains`): ``"auto"`` (the default) designs gains for each
controller from the plant the replays use and the log's rate (`trackan.control.design_gains`:
a stated design rule per controller, checked stable); ``"paper"`` takes the paper's Table 1;
a mapping gives some controllers' gains, and the others get ``"auto"``.
`Analysis.gains_source` says, per controller, which and by what rule.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from trackan.errors import IdentificationError
from trackan.model.drive import DriveParams
from trackan.run import SIDES, FieldRun

__all__ = ["GAINS_CHOICES", "Analysis", "SweepRequest", "analyse", "choose_gains",
           "choose_plant"]

#: The named gain choices (besides a mapping of gains).
GAINS_CHOICES = ("auto", "paper")


@dataclass(frozen=True)
class SweepRequest:
    """A sweep to run after the replays (`trackan.tune.sweep` options)."""

    controller: str
    space: Mapping[str, Any]
    method: str = "lhs"
    n: int | None = 256
    seed: int = 0


@dataclass
class Analysis:
    """What `analyse` produced for one run.

    Attributes:
        run: the FieldRun.
        fit: the drive identification (`trackan.identify.DriveFit`), when it ran.
        plant: side → the drive plant the replays used.
        plant_source: ``"given"``, ``"identified"`` or ``"nominal"``.
        result: the replays (`trackan.engine.ReplayResult`), when they ran.
        sweep: the sweep (`trackan.tune.SweepResult`), when it ran.
        gains_source: controller → where its replay gains came from (``"given"``,
            ``"paper (Table 1)"``, ``"auto: <the design rule>"``).
        identify_error: why the identification asked for could not be done, else None.
        notes: what could not be done and why (one line each).
    """

    run: FieldRun
    fit: Any = None
    plant: dict[str, DriveParams] = field(default_factory=dict)
    plant_source: str = "nominal"
    result: Any = None
    sweep: Any = None
    gains_source: dict[str, str] = field(default_factory=dict)
    identify_error: str | None = None
    notes: list[str] = field(default_factory=list)


def choose_plant(given: DriveParams | Mapping[str, DriveParams] | None, fit: Any
                 ) -> tuple[dict[str, DriveParams], str]:
    """The plant rule of the module docstring: (side → plant, source)."""
    if given is not None:
        if isinstance(given, DriveParams):
            return {s: given for s in SIDES}, "given"
        return dict(given), "given"
    if fit is not None:
        ident = fit.params()
        if set(ident) == set(SIDES):
            return ident, "identified"
    return {s: DriveParams.nominal() for s in SIDES}, "nominal"


def choose_gains(controllers: Sequence[str], gains: str | Mapping[str, Any] | None,
                 plant: Mapping[str, DriveParams], dt: float
                 ) -> tuple[dict[str, Any], dict[str, str]]:
    """The gains rule of the module docstring: (controller → gains, controller → source).
    ``auto`` designs for the mean of the sides' (m, n)."""
    from trackan.control import coerce_gains, design_gains
    from trackan.errors import ConfigError

    if gains is None:
        gains = "auto"
    if isinstance(gains, str) and gains not in GAINS_CHOICES:
        raise ConfigError(f"gains must be one of {', '.join(GAINS_CHOICES)} or a mapping of "
                          f"controller → gains, got {gains!r}")
    given = {} if isinstance(gains, str) else dict(gains)
    ps = list(plant.values()) or [DriveParams.nominal()]
    m = sum(p.m for p in ps) / len(ps)
    n = sum(p.n for p in ps) / len(ps)
    out: dict[str, Any] = {}
    source: dict[str, str] = {}
    for c in controllers:
        if c in given:
            out[c], source[c] = coerce_gains(c, given[c]), "given"
        elif gains == "paper":
            out[c], source[c] = coerce_gains(c, None), "paper (Table 1)"
        else:
            out[c], rule = design_gains(c, m, n, dt)
            source[c] = f"auto: {rule}"
    return out, source


def _open(source: FieldRun | str | Path, preset: str | None, signal_map: Any, vehicle: Any
          ) -> FieldRun:
    if isinstance(source, FieldRun):
        return source
    from trackan.io import open_run

    return open_run(Path(source), preset=preset, signal_map=signal_map, vehicle=vehicle)


def analyse(
    source: FieldRun | str | Path,
    *,
    preset: str | None = None,
    signal_map: Any = None,
    vehicle: Any = None,
    identify: bool = True,
    load_model: str = "coulomb",
    controllers: Sequence[str] = ("aitsm", "smc", "pid"),
    gains: str | Mapping[str, Any] | None = "auto",
    plant: DriveParams | Mapping[str, DriveParams] | None = None,
    sweep: SweepRequest | None = None,
    replay_options: Mapping[str, Any] | None = None,
) -> Analysis:
    """Open ``source`` and run the steps asked for (module docstring).

    Args:
        source: a FieldRun or the path of any supported log.
        preset, signal_map, vehicle: how to read a raw log (`trackan.io.open_run`).
        identify: identify the drive (needs ω and u on both sides; a run that cannot be
            identified gets a note, not an error).
        load_model: the identification's load model.
        controllers: the controllers to replay (none: no replay).
        gains: ``"auto"``, ``"paper"`` or controller → gains for the replays (`choose_gains`;
            None is ``"auto"``).
        plant: a plant for the replays instead of the rule of `choose_plant`.
        sweep: a sweep to run on the same plant.
        replay_options: further keyword arguments of `trackan.engine.replay`.
    """
    run = _open(source, preset, signal_map, vehicle)
    out = Analysis(run)
    cols = run.data.columns
    if identify:
        from trackan.identify import identify_drive

        try:
            out.fit = identify_drive(run, load_model=load_model)
        except IdentificationError as err:
            out.identify_error = str(err)
            out.notes.append(f"identification not possible: {err}")
    out.plant, out.plant_source = choose_plant(plant, out.fit)
    refs = all(f"{s}.omega_ref" in cols for s in SIDES)
    if controllers and refs:
        from trackan.engine import replay

        opts = dict(replay_options or {})
        if opts.get("disturbance", "reconstructed") in ("reconstructed", "exact") and not all(
                f"{s}.{g}" in cols for s in SIDES for g in ("omega", "u")):
            opts["disturbance"] = "none"
            out.notes.append("no logged load: the log lacks ω or u of a side, so the replays "
                             "run against the plant without a load")
        rate = opts.get("rate_hz")
        dt = 1.0 / rate if rate else run.dt
        used, out.gains_source = choose_gains(controllers, gains, out.plant, dt)
        out.result = replay(run, controllers=tuple(controllers), gains=used, plant=out.plant,
                            **opts)
    elif controllers:
        out.notes.append("no replay: the run has no per-side reference ω_ref")
    if sweep is not None:
        from trackan.tune import Space
        from trackan.tune import sweep as run_sweep

        space = Space.from_mapping(sweep.controller, sweep.space)
        out.sweep = run_sweep(run, sweep.controller, space, method=sweep.method, n=sweep.n,
                              seed=sweep.seed, plant=out.plant, progress=False)
    return out
