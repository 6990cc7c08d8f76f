"""trackan's own files, read and written in this module only.

* **Gains files** (`read_gains`, `gains_toml`): TOML tables named after a registered
  controller, with gain-field keys::

      [aitsm]
      k1 = 0.5
      variant = "corrected"

* **Params files** (`read_params`, `params_toml`): ``[left]`` and ``[right]`` tables with the
  drive's ``m`` and ``n`` (written only when determined), their intervals, load terms, verdict
  and fit quality, and an optional ``[soil]`` table — what ``trackan identify -o`` writes and
  ``trackan replay --params`` reads.
* **The batch output folder** (`BatchLayout`): ``OUT/results.parquet``, ``OUT/failures.csv``,
  ``OUT/index.html`` and per log ``OUT/files/<name>-<hash>/`` holding ``run.parquet``,
  ``params.toml``, ``sweep.parquet``, ``report.html`` and ``done.json``.

Every write goes through `trackan._atomic` (a unique temporary file, then a rename).
"""

from __future__ import annotations

import hashlib
import json
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from trackan._toml import read_toml
from trackan.control import CONTROLLERS
from trackan.control._gains import gains_from_mapping
from trackan.errors import ConfigError
from trackan.model.drive import DriveParams
from trackan.run import SIDES

__all__ = ["BatchLayout", "Slot", "gains_toml", "params_toml", "read_gains", "read_params",
           "read_soil_table", "soil_toml"]


# -- gains ----------------------------------------------------------------------------------------


def read_gains(path: Path) -> dict[str, Any]:
    """A gains TOML → controller name → gains dataclass (checked by name and type)."""

    doc = read_toml(path, "gains")
    unknown = [k for k in doc if k not in CONTROLLERS]
    if unknown:
        raise ConfigError(
            f"{path}: unknown table(s) {', '.join(unknown)}; expected {', '.join(CONTROLLERS)}"
        )
    out: dict[str, Any] = {}
    for name, table in doc.items():
        if not isinstance(table, dict):
            raise ConfigError(f"{path}: [{name}] must be a table of gains")
        out[name] = gains_from_mapping(CONTROLLERS[name].gains, table, where=f"{path} [{name}]")
    return out


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    return repr(float(v))


def gains_toml(controller: str, gains: Any, header: str | None = None) -> str:
    """The gains file of one gain set (every field, so nothing falls back to a default)."""
    lines = [f"# {header}"] if header else []
    lines.append(f"[{controller}]")
    lines += [f"{k} = {_toml_value(v)}" for k, v in gains.to_dict().items()]
    return "\n".join(lines) + "\n"


# -- params ---------------------------------------------------------------------------------------


def read_params(path: Path) -> tuple[dict[str, DriveParams], list[str]]:
    """A params TOML → (side → DriveParams, warnings). Keys beyond ``m`` and ``n`` (the
    intervals ``trackan identify`` writes) are kept out of the plant; a side identified with a
    verdict other than ``ok`` is used and warned about."""
    doc = read_toml(path, "params")
    out: dict[str, DriveParams] = {}
    warnings: list[str] = []
    for side in SIDES:
        tab = doc.get(side)
        if not isinstance(tab, dict):
            raise ConfigError(f"{path}: missing table [{side}] with m and n")
        try:
            m, n = tab["m"], tab["n"]
        except KeyError as err:
            raise ConfigError(f"{path}: [{side}] lacks key {err.args[0]!r}") from err
        if isinstance(m, bool) or isinstance(n, bool) or not (
            isinstance(m, int | float) and isinstance(n, int | float)
        ):
            raise ConfigError(f"{path}: [{side}] m and n must be numbers")
        try:
            out[side] = DriveParams(float(m), float(n))
        except ValueError as err:
            raise ConfigError(f"{path}: [{side}] {err}") from err
        verdict = tab.get("verdict")
        if isinstance(verdict, str) and verdict != "ok":
            warnings.append(f"{path} [{side}] was identified with verdict {verdict!r}; using "
                            "m, n anyway")
    return out, warnings


def params_toml(fit: Any, soil: Any = None) -> str:
    """The params file of a `trackan.identify.DriveFit` (and a `SoilFit`)."""
    lines = [f"# trackan identify: load model {fit.load_model!r}, dt = {fit.dt:g} s"]
    for s, f in fit.sides.items():
        lines.append(f"\n[{s}]")
        if f.m is not None and f.n is not None:
            lines += [f"m = {f.m!r}", f"n = {f.n!r}",
                      f"m_ci = [{f.ci['m'][0]!r}, {f.ci['m'][1]!r}]",
                      f"n_ci = [{f.ci['n'][0]!r}, {f.ci['n'][1]!r}]"]
        else:
            lines.append("# m, n not determined by this log")
        for k, v in f.load.items():
            if v is not None:
                lines.append(f"{json.dumps(k)} = {v!r}")
        lines += [f'verdict = "{f.verdict}"', f"r2 = {f.r2!r}", f"nrmse = {f.nrmse!r}"]
    text = "\n".join(lines) + "\n"
    return text + soil_toml(soil) if soil is not None else text


def soil_toml(soil: Any) -> str:
    """The ``[soil]`` table of a params file from a `trackan.identify.SoilFit`: the determined
    values and the list of undetermined ones."""
    lines = ["\n[soil]"]
    lines += [f"{k} = {soil.values[k]!r}" for k in soil.determined]
    lines.append(f"undetermined = {json.dumps(list(soil.undetermined))}")
    return "\n".join(lines) + "\n"


def read_soil_table(path: Path) -> Mapping[str, Any] | None:
    """The ``[soil]`` table of a params file, when it has one."""
    doc = read_toml(path, "params")
    soil = doc.get("soil")
    return soil if isinstance(soil, Mapping) else None


# -- the batch output folder ----------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Slot:
    """The output folder of one log in a batch."""

    folder: Path

    run = property(lambda self: self.folder / "run.parquet", doc="The FieldRun (Parquet).")
    params = property(lambda self: self.folder / "params.toml", doc="The identified plant.")
    sweep = property(lambda self: self.folder / "sweep.parquet", doc="The sweep table.")
    report = property(lambda self: self.folder / "report.html", doc="The HTML report.")
    done = property(lambda self: self.folder / "done.json", doc="Resume record: key and rows.")


@dataclass(frozen=True, slots=True)
class BatchLayout:
    """Where a batch writes what, under its output folder ``out``."""

    out: Path

    results = property(lambda self: self.out / "results.parquet",
                       doc="One row per file × side × controller.")
    failures = property(lambda self: self.out / "failures.csv", doc="file,error per failure.")
    index = property(lambda self: self.out / "index.html", doc="Links to the reports.")
    files = property(lambda self: self.out / "files", doc="The per-file folders.")

    def slot(self, path: Path) -> Slot:
        """The per-file output folder: a sanitised name plus a hash of the absolute input
        path; never outside ``out/files``."""
        safe = re.sub(r"[^A-Za-z0-9._-]+", "_", path.name).strip("._") or "log"
        tag = hashlib.sha256(str(path.resolve()).encode()).hexdigest()[:10]
        folder = (self.files / f"{safe[:60]}-{tag}").resolve()
        if self.files.resolve() not in folder.parents:  # cannot happen after sanitising
            raise ConfigError(f"output folder for {path} would leave {self.out}")
        return Slot(folder)

    def slots(self) -> list[Slot]:
        """The slots that hold a run, in name order."""
        if not self.files.is_dir():
            return []
        return [Slot(d) for d in sorted(self.files.iterdir()) if (d / "run.parquet").is_file()]

    def is_batch(self) -> bool:
        """Does ``out`` hold a batch's output?"""
        return self.out.is_dir() and self.results.is_file() and self.files.is_dir()

    @staticmethod
    def of_slot(folder: Path) -> Slot | None:
        """``folder`` as a slot when it holds a run (``trackan report OUT/files/x``)."""
        return Slot(folder) if folder.is_dir() and (folder / "run.parquet").is_file() else None
