"""Reproduction 'field-rotation' (seed ch. 2, Fig. 14): figure, seed rows, independent oracles."""

import erfa
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsim.reproduce import field_rotation
from jaxsim.trajectory import (
    ELT_LATITUDE,
    OMEGA_EARTH,
    field_rotation_acceleration,
    field_rotation_rate,
    hour_angle_declination,
    max_field_rotation_rate,
    max_field_rotation_rate_closed_form,
)

LAT = float(ELT_LATITUDE)


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    return field_rotation.run(tmp_path_factory.mktemp("field_rotation"), quick=True)


def test_writes_the_figure(result):
    assert len(result.figures) == 1
    path = result.figures[0]
    assert path.suffix == ".png" and path.stat().st_size > 10_000
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_every_compared_row_passes(result):
    compared = [r for r in result.rows if r.passed is not None]
    assert len(compared) >= 10
    assert all(r.passed for r in compared), "\n" + result.table()
    seed_rows = [r for r in compared if not isinstance(r.seed, str)]
    assert {r.seed for r in seed_rows} >= {15.0, 1.091e-3, 3.0}


def test_worst_case_rate_against_the_requirement(result):
    row = next(r for r in result.rows if r.quantity.startswith("max |dF_N/dt| for zd >= 1.5"))
    assert row.ours == pytest.approx(0.1452, abs=5e-4)  # deg/s, far below 3 deg/s
    assert row.ours <= 3.0


def _erfa_rate(dec, ha, dh=1e-6):
    """Central difference of ERFA's F_N = -q - a in the hour angle, times the sidereal rate."""
    dq = np.angle(np.exp(1j * (erfa.hd2pa(ha + dh, dec, LAT) - erfa.hd2pa(ha - dh, dec, LAT))))  # wrapped
    da = erfa.hd2ae(ha + dh, dec, LAT)[1] - erfa.hd2ae(ha - dh, dec, LAT)[1]
    return OMEGA_EARTH * (-dq - da) / (2 * dh)


def test_autodiff_rate_matches_erfa_finite_differences_near_the_zenith():
    dec = LAT + np.deg2rad(np.array([-1.5, -0.7, 0.3, 1.5, 6.0]))[:, None]
    ha = np.deg2rad(np.linspace(-20.0, 20.0, 81))[None, :]
    ours = np.asarray(field_rotation_rate(jnp.asarray(dec), jnp.asarray(ha)))
    ref = _erfa_rate(dec + 0 * ha, ha + 0 * dec)
    assert np.max(np.abs(ours - ref) / np.max(np.abs(ref), axis=1, keepdims=True)) < 1e-5
    acc = np.asarray(field_rotation_acceleration(jnp.asarray(dec), jnp.asarray(ha)))
    dh = 1e-4
    acc_fd = OMEGA_EARTH * (_erfa_rate(dec + 0 * ha, ha + dh) - _erfa_rate(dec + 0 * ha, ha - dh)) / (2 * dh)
    assert np.max(np.abs(acc - acc_fd) / np.max(np.abs(acc_fd), axis=1, keepdims=True)) < 1e-4


def test_hour_angle_declination_inverts_erfa():
    az = np.linspace(0.0, 2 * np.pi, 37)
    alt = np.deg2rad(np.linspace(5.0, 89.0, 37))
    ha, dec = hour_angle_declination(jnp.asarray(az), jnp.asarray(alt))
    ha_e, dec_e = erfa.ae2hd(az, alt, LAT)
    assert np.max(np.abs(np.angle(np.exp(1j * (np.asarray(ha) - ha_e))))) < 1e-12
    assert np.max(np.abs(np.asarray(dec) - dec_e)) < 1e-12


@pytest.mark.parametrize("zd_deg", [0.2, 1.5, 5.0, 30.0])
def test_max_rate_closed_form_and_near_zenith_formula(zd_deg):
    z = np.deg2rad(zd_deg)
    found = float(max_field_rotation_rate(z))
    closed = float(max_field_rotation_rate_closed_form(z))
    assert found == pytest.approx(closed, rel=1e-6)
    # Near the zenith the maximum is the transit rate omega cos(lat) / sin(zd) (ERFA oracle at transit).
    transit = abs(float(_erfa_rate(np.array(LAT - z), np.array(0.0))))
    assert transit == pytest.approx(OMEGA_EARTH * np.cos(LAT) / np.sin(z), rel=1e-5)
    assert closed / transit - 1 == pytest.approx(np.sqrt(1 + np.sin(z) ** 2) - 1, abs=1e-5)
    # A brute-force ERFA scan just outside the limit never beats the closed form.
    az = np.linspace(0.0, 2 * np.pi, 721)
    for zz in (z, z * 1.05):
        ha, dec = erfa.ae2hd(az, np.pi / 2 - zz + 0 * az, LAT)
        assert np.max(np.abs(_erfa_rate(dec, ha))) <= closed * (1 + 1e-5)
