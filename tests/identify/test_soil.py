"""Soil identification: rig tables against Wong's values, what one width or one pressure
cannot split, and the driving-log fit."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from trackan.cli import app
from trackan.identify import identify_soil
from trackan.model.drive import DriveParams
from trackan.model.terrain import SOIL_PRESETS, bekker_pressure, janosi_shear

SAMPLES = Path(__file__).resolve().parents[2] / "data_samples"
TRUE = DriveParams(0.06, 0.8)
SIDES = ("left", "right")


def _rig(name: str, seed: int, widths: tuple[float, ...], sigmas: tuple[float, ...]
         ) -> tuple[list[tuple[float, np.ndarray, np.ndarray]], list[tuple[float, np.ndarray,
                                                                          np.ndarray]]]:
    s = SOIL_PRESETS[name]
    rng = np.random.default_rng(seed)
    z = np.linspace(0.005, 0.08, 25)
    plate = [(b, z, np.asarray(bekker_pressure(z, b, s)) * (1 + 0.03 * rng.standard_normal(25)))
             for b in widths]
    j = np.linspace(0.001, 0.1, 25)
    shear = [(sg, j, np.asarray(janosi_shear(j, sg, s)) * (1 + 0.03 * rng.standard_normal(25)))
             for sg in sigmas]
    return plate, shear


@pytest.mark.parametrize("name", ["lete-sand", "clayey-soil", "heavy-clay"])
def test_rig_tables_recover_wongs_values_within_5_percent(name: str) -> None:
    s = SOIL_PRESETS[name]
    plate, shear = _rig(name, 11, (0.025, 0.05, 0.1, 0.2), (3e3, 10e3, 30e3, 60e3))
    fit = identify_soil(plate, shear)
    for k in ("n", "kc", "kphi", "c", "phi", "K"):
        assert k in fit.determined, (k, fit.undetermined)
        assert fit.values[k] == pytest.approx(getattr(s, k), rel=0.05), k
        lo, hi = fit.ci[k]
        assert lo < fit.values[k] < hi


def test_one_plate_width_refuses_to_split_kc_and_kphi() -> None:
    plate, shear = _rig("clayey-soil", 2, (0.1,), (30e3,))
    fit = identify_soil(plate, shear)
    assert {"kc", "kphi", "c", "phi"} <= set(fit.undetermined)
    assert "kc" not in fit.values and "k_eq" in fit.determined
    s = SOIL_PRESETS["clayey-soil"]
    assert fit.values["k_eq"] == pytest.approx(s.k_eq(0.1), rel=0.05)
    assert fit.values["tau_max"] == pytest.approx(s.c + 30e3 * math.tan(s.phi), rel=0.05)


def test_dry_sand_kc_is_too_small_to_determine_and_says_so() -> None:
    """Dry sand's kc/b is about 1 % of kφ: 3 % noise hides it, and the fit says so."""
    plate, shear = _rig("dry-sand", 5, (0.025, 0.05, 0.1, 0.2), (3e3, 10e3, 30e3, 60e3))
    fit = identify_soil(plate, shear)
    assert "kc" in fit.undetermined and "kphi" in fit.determined
    assert fit.values["kphi"] == pytest.approx(SOIL_PRESETS["dry-sand"].kphi, rel=0.05)


def test_soil_from_a_driving_log_lists_what_it_cannot_determine() -> None:
    res = CliRunner().invoke(app, ["identify", str(SAMPLES / "field_L_sandy_loam_aitsm.parquet"),
                                   "--soil", "--json"])
    assert res.exit_code == 0, res.output
    soil = json.loads(res.stdout)["soil"]
    assert {"c", "phi", "compaction"} <= set(soil["undetermined"])
    assert any("F_max = A·c + W·tanφ" in n for n in soil["notes"])


