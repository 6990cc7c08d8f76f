"""Terrain functions: closed forms, numerical integration of eq 5, physical sanity."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from trackan.model import terrain as tr

SAND = tr.SOIL_PRESETS["dry-sand"].with_(K=0.025)
B_, L_, W_ = 0.1, 0.5, 250.0


def test_the_issue_numbers_on_dry_sand() -> None:
    assert tr.sinkage(W_, B_, L_, SAND) == pytest.approx(5.47e-3, rel=0.01)
    assert tr.compaction_resistance(W_, B_, L_, SAND) == pytest.approx(1.30, rel=0.01)
    assert tr.max_thrust(W_, B_, L_, SAND) == pytest.approx(184.9, rel=0.01)
    assert tr.tractive_effort(0.05, W_, B_, L_, SAND) == pytest.approx(68.0, rel=0.01)
    assert tr.tractive_effort(0.20, W_, B_, L_, SAND) == pytest.approx(139.5, rel=0.01)


def test_wong_units_are_converted() -> None:
    s = tr.SOIL_PRESETS["dry-sand"]
    assert (s.n, s.kc, s.kphi, s.c) == (1.1, 990.0, 1528430.0, 1040.0)
    assert s.phi == pytest.approx(math.radians(28.0))
    assert set(tr.SOIL_PRESETS) >= {"dry-sand", "sandy-loam", "clayey-soil", "heavy-clay",
                                    "snow", "lete-sand"}
    with pytest.raises(ValueError, match="unknown soil"):
        tr.soil("moon")


@pytest.mark.parametrize("slip", [0.01, 0.05, 0.2, 0.6, 1.0])
@pytest.mark.parametrize("name", ["dry-sand", "clayey-soil", "snow"])
def test_closed_form_thrust_equals_eq5_integration(slip: float, name: str) -> None:
    s = tr.SOIL_PRESETS[name]
    closed = tr.tractive_effort(slip, W_, B_, L_, s)
    assert tr.tractive_effort_numeric(slip, W_, B_, L_, s) == pytest.approx(closed, rel=1e-6)
    # and against scipy's adaptive quadrature of b·∫ τ(i·x) dx
    p = W_ / (B_ * L_)
    val, _ = quad(lambda x: float(tr.janosi_shear(slip * x, p, s)), 0.0, L_)
    assert B_ * val == pytest.approx(closed, rel=1e-9)


def test_sinkage_and_compaction_against_integration_of_eq1() -> None:
    """Rc is the work of pressing the track down: b·∫_0^z0 p(z) dz."""
    for s in tr.SOIL_PRESETS.values():
        z0 = tr.sinkage(W_, B_, L_, s)
        assert float(tr.bekker_pressure(z0, B_, s)) * B_ * L_ == pytest.approx(W_, rel=1e-9)
        work, _ = quad(lambda z, s=s: float(tr.bekker_pressure(z, B_, s)), 0.0, z0)
        assert tr.compaction_resistance(W_, B_, L_, s) == pytest.approx(B_ * work, rel=1e-6)


def test_thrust_rises_with_slip_and_saturates() -> None:
    slips = np.linspace(0.001, 1.0, 200)
    f = tr.tractive_effort(slips, W_, B_, L_, SAND)
    assert np.all(np.diff(f) > 0)
    fmax = tr.max_thrust(W_, B_, L_, SAND)
    assert f[-1] < fmax and f[-1] > 0.95 * fmax
    assert tr.tractive_effort(1e6, W_, B_, L_, SAND) == pytest.approx(fmax, rel=1e-6)
    assert tr.tractive_effort(-0.1, W_, B_, L_, SAND) == -tr.tractive_effort(0.1, W_, B_, L_, SAND)
    assert tr.tractive_effort(0.0, W_, B_, L_, SAND) == 0.0
    assert tr.tractive_effort(1e-7, W_, B_, L_, SAND) > 0.0


def test_sinkage_rises_with_load_and_falls_with_stiffer_soil() -> None:
    z = [tr.sinkage(w, B_, L_, SAND) for w in (100.0, 250.0, 500.0)]
    assert z[0] < z[1] < z[2]
    stiff = SAND.with_(kphi=SAND.kphi * 3)
    assert tr.sinkage(W_, B_, L_, stiff) < tr.sinkage(W_, B_, L_, SAND)
    assert tr.compaction_resistance(W_, B_, L_, stiff) < tr.compaction_resistance(W_, B_, L_, SAND)


def test_turn_integrals_and_turning_resistance() -> None:
    out = tr.turn_shear_forces(0.2, 0.2, W_, W_, B_, L_, 0.55, SAND)
    # equal slips: mirror-symmetric tracks, lateral forces opposite, no moment
    assert out["Fy_left"] == pytest.approx(out["Fy_right"])
    assert out["Fx_left"] == pytest.approx(-out["Fx_right"])
    assert out["Mz"] == pytest.approx(0.0, abs=1e-9)
    more = tr.turn_shear_forces(0.1, 0.4, W_, W_, B_, L_, 0.55, SAND)
    assert abs(more["Fx_right"]) > abs(more["Fx_left"])
    # Wong: μ_t falls with the turn radius
    m_tight = tr.turning_resistance(500.0, L_, 0.5, 0.55)
    m_wide = tr.turning_resistance(500.0, L_, 10.0, 0.55)
    assert m_tight > m_wide > 0
    assert m_tight == pytest.approx(0.5 / (0.925 + 0.15 * 0.5 / 0.55) * 500 * L_ / 4)


def test_bad_soil_values() -> None:
    with pytest.raises(ValueError, match="phi"):
        SAND.with_(phi=2.0)
    with pytest.raises(ValueError, match="K must be"):
        SAND.with_(K=0.0)
