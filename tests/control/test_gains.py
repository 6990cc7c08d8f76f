"""Gain records: Table 1 defaults, validation, construction from mappings and tables."""

from __future__ import annotations

import pandas as pd
import pytest

import trackan as ta
from trackan.control._gains import gains_from_mapping, gains_to_array


def test_table1_defaults() -> None:
    a = ta.AITSMGains()
    assert (a.k1, a.k2, a.lambda0, a.eta0, a.eta1, a.eta2) == (20, 20, 20, 300, 60, 300)
    assert (a.mu1, a.mu2, a.mu3, a.xi1, a.eps1, a.eps2) == (2.5, 0.4, 0.25, 80, 2.3, 0.002)
    assert a.xi2 == 5 and "xi2" in ta.TABLE1_ASSUMPTIONS
    assert (a.m0, a.n0, a.variant) == (0.043, 1.025, "corrected")
    assert (ta.SMCGains().k, ta.SMCGains().eta, ta.SMCGains().variant) == (3.2, 0.51, "paper")
    p = ta.PIDGains()
    assert (p.kp, p.ki, p.kd, p.anti_windup) == (8.2, 1.3, 0.1, True)


@pytest.mark.parametrize(
    ("cls", "kw", "match"),
    [
        (ta.AITSMGains, {"mu2": 0.0}, "mu2 must be > 0"),
        (ta.AITSMGains, {"lambda0": 5000.0}, "lambda0"),
        (ta.AITSMGains, {"variant": "typo"}, "variant must be one of"),
        (ta.AITSMGains, {"eta0": -1.0}, "eta0 must be >= 0"),
        (ta.SMCGains, {"boundary": -0.1}, "boundary"),
        (ta.SMCGains, {"variant": "x"}, "variant"),
        (ta.PIDGains, {"kp": float("nan")}, "kp must be finite"),
        (ta.PIDGains, {"d_filter_tau": -1.0}, "d_filter_tau"),
    ],
)
def test_invalid_gains(cls: type, kw: dict[str, object], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        cls(**kw)


def test_from_mapping_reports_keys_and_types() -> None:
    g = gains_from_mapping(ta.AITSMGains, {"k1": 1, "variant": "paper"})
    assert g.k1 == 1.0 and g.variant == "paper"
    with pytest.raises(ta.ConfigError, match=r"unknown key.*kk1"):
        gains_from_mapping(ta.AITSMGains, {"kk1": 1.0})
    with pytest.raises(ta.ConfigError, match="k1 must be a number"):
        gains_from_mapping(ta.AITSMGains, {"k1": "big"})
    with pytest.raises(ta.ConfigError, match="anti_windup must be true or false"):
        gains_from_mapping(ta.PIDGains, {"anti_windup": "yes"})


def test_table_to_matrix_uses_defaults_and_names_bad_rows() -> None:
    mat, gl = gains_to_array(ta.SMCGains, pd.DataFrame({"k": [1.0, 2.0]}))
    # SMC carries its own m0, n0 (architecture issue): k, eta, variant, boundary, m0, n0
    assert mat.shape == (2, 6) and gl[1] == ta.SMCGains(k=2.0)
    with pytest.raises(ta.ConfigError, match="row 1"):
        gains_to_array(ta.SMCGains, pd.DataFrame({"k": [1.0, float("inf")]}))
    with pytest.raises(ta.ConfigError, match="unknown column"):
        gains_to_array(ta.SMCGains, pd.DataFrame({"q": [1.0]}))
