"""Field rotation against ERFA (pyerfa), the independent reference."""

import erfa
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxsim.cli import main
from jaxsim.profiles import PROFILES, evaluate, profile_params
from jaxsim.trajectory import ELT_LATITUDE, OMEGA_EARTH, altitude, parallactic_angle

LAT = float(ELT_LATITUDE)
# Targets south of the zenith (dec < lat), near it, and north of it; both sides of the meridian.
DECS = np.deg2rad([-80.0, -60.0, -40.0, -28.0, -21.0, -10.0, 0.0, 20.0, 45.0])
HAS = np.deg2rad(np.linspace(-150.0, 150.0, 61))


def _wrap(x):
    return (x + np.pi) % (2 * np.pi) - np.pi


def test_parallactic_and_altitude_match_erfa_on_a_grid():
    dec, ha = np.meshgrid(DECS, HAS, indexing="ij")
    q = np.asarray(jax.jit(parallactic_angle)(jnp.asarray(dec), jnp.asarray(ha)))
    alt = np.asarray(jax.jit(altitude)(jnp.asarray(dec), jnp.asarray(ha)))
    q_erfa = erfa.hd2pa(ha, dec, LAT)
    _, el_erfa = erfa.hd2ae(ha, dec, LAT)
    assert np.max(np.abs(_wrap(q - q_erfa))) < 1e-9
    assert np.max(np.abs(alt - el_erfa)) < 1e-9


@pytest.mark.parametrize("dec_deg,ha_hours", [(-60, -2.0), (-40, 1.0), (-21, -0.5), (0, 0.3), (20, -1.5)])
def test_theta_ref_increments_equal_erfa_field_rotation(dec_deg, ha_hours):
    dec, ha0 = np.deg2rad(dec_deg), ha_hours * np.pi / 12
    t = np.linspace(0.0, 3600.0, 181)
    p = profile_params("field", dec=dec, ha=ha0)
    theta = np.asarray(jax.vmap(lambda s: evaluate(PROFILES["field"][0], p, s).theta)(jnp.asarray(t)))
    ha = ha0 + OMEGA_EARTH * t
    _, el = erfa.hd2ae(ha, dec, LAT)
    f_n = -np.unwrap(erfa.hd2pa(ha, dec, LAT)) - el  # Nasmyth A: F_N = -q - a
    assert np.max(np.abs(theta - (f_n - f_n[0]))) < 1e-9


def test_rate_and_acceleration_are_derivatives_of_the_angle():
    # Central differences of ERFA's F_N as the oracle for the autodiff rates.
    dec, ha0 = np.deg2rad(-30.0), -0.4
    p = profile_params("field", dec=dec, ha=ha0)
    ref = evaluate(PROFILES["field"][0], p, jnp.asarray(100.0))
    dt = 1.0

    def f_n(t):
        ha = ha0 + OMEGA_EARTH * t
        return -erfa.hd2pa(ha, dec, LAT) - erfa.hd2ae(ha, dec, LAT)[1]

    omega_fd = (f_n(100 + dt) - f_n(100 - dt)) / (2 * dt)
    alpha_fd = (f_n(100 + dt) - 2 * f_n(100) + f_n(100 - dt)) / dt**2
    assert float(ref.omega) == pytest.approx(omega_fd, rel=1e-6)
    assert float(ref.alpha) == pytest.approx(alpha_fd, rel=1e-3)


def test_trajectory_command_writes_columns_and_refuses_the_zenith(tmp_path, capsys):
    out = tmp_path / "track.csv"
    assert main(["trajectory", "--dec", "-40", "--ha", "-1", "--duration", "600", "--rate", "0.1", "--out", str(out)]) == 0
    lines = out.read_text().splitlines()
    assert lines[0] == "t,theta_ref,omega_ref,alpha_ref,alt,parallactic"
    data = np.loadtxt(out, delimiter=",", skiprows=1)
    assert data.shape == (61, 6)
    _, el = erfa.hd2ae(-np.pi / 12 + OMEGA_EARTH * data[:, 0], np.deg2rad(-40), LAT)
    assert np.max(np.abs(data[:, 4] - el)) < 1e-9
    bad = tmp_path / "zenith.csv"
    assert main(["trajectory", "--dec", "-24.6", "--ha", "-0.05", "--duration", "600", "--zenith-limit", "2",
                 "--out", str(bad)]) == 2
    assert "zenith limit" in capsys.readouterr().err
    assert not bad.exists()


def _erfa_fn(dec, ha):
    return -erfa.hd2pa(ha, dec, LAT) - erfa.hd2ae(ha, dec, LAT)[1]


def test_pointing_error_and_start_delay_match_erfa_and_are_linear():
    from jaxsim.trajectory import commanded_minus_true_field, pointing_error_rotation, start_delay_rotation

    dec, ha = np.deg2rad(-35.0), -0.3
    d_dec = np.deg2rad(1.0 / 3600)  # 1 arcsec pointing error
    ours = float(pointing_error_rotation(dec, ha, d_dec))
    assert ours == pytest.approx(_erfa_fn(dec, ha) - _erfa_fn(dec + d_dec, ha), abs=1e-12)
    # Eq. 22 is linear in d_dec for small errors: twice the error, twice the rotation error.
    assert float(pointing_error_rotation(dec, ha, 2 * d_dec)) == pytest.approx(2 * ours, rel=1e-4)
    delay = 5.0  # s
    ours_t = float(start_delay_rotation(dec, ha, delay))
    assert ours_t == pytest.approx(_erfa_fn(dec, ha) - _erfa_fn(dec, ha + OMEGA_EARTH * delay), abs=1e-12)
    # Over a 120 s exposure the preset-track error starts at zero and equals ERFA's increments.
    t = np.array([0.0, 60.0, 120.0])
    err = np.asarray(commanded_minus_true_field(dec, ha, jnp.asarray(t), d_dec, delay))
    hc, dc = ha + OMEGA_EARTH * delay, dec + d_dec
    expected = ((_erfa_fn(dc, hc + OMEGA_EARTH * t) - _erfa_fn(dc, hc))
                - (_erfa_fn(dec, ha + OMEGA_EARTH * t) - _erfa_fn(dec, ha)))
    assert err[0] == 0.0 and np.max(np.abs(err - expected)) < 1e-12


def test_refraction_raises_the_apparent_altitude_by_the_standard_amount():
    from jaxsim.trajectory import refraction

    # Independent formula: Bennett (1982), R = 1/tan(h_app + 7.31/(h_app + 4.4)) arcmin for the
    # apparent altitude; Saemundsson's inverse agrees with it to ~0.1 arcmin (Meeus, ch. 16).
    for alt_deg in (10.0, 20.0, 45.0, 70.0):
        r = np.rad2deg(float(refraction(np.deg2rad(alt_deg), 1010.0, 10.0))) * 60  # arcmin
        h_app = alt_deg + r / 60
        bennett = 1.0 / np.tan(np.deg2rad(h_app + 7.31 / (h_app + 4.4)))
        assert r == pytest.approx(bennett, abs=0.1)
    # Proportional to pressure; the ELT's ~750 hPa gives ~74 % of sea level.
    ratio = float(refraction(np.deg2rad(30.0), 750.0, 10.0) / refraction(np.deg2rad(30.0), 1010.0, 10.0))
    assert ratio == pytest.approx(750 / 1010, rel=1e-12)


@pytest.mark.parametrize("dec_deg,ha_hours", [(-60, -2.0), (0, 0.3), (20, -1.5)])
def test_refracted_field_profile_equals_erfa_with_the_refraction_of_the_true_altitude(dec_deg, ha_hours):
    # The profile's angle-addition form (trajectory.field_rotation_track) against ERFA's q and
    # altitude plus the refraction formula (itself checked against Bennett above).
    from jaxsim.trajectory import refraction

    dec, ha0 = np.deg2rad(dec_deg), ha_hours * np.pi / 12
    t = np.linspace(0.0, 1800.0, 91)
    p = profile_params("field", dec=dec, ha=ha0, refraction=1.0, pressure=700.0, temperature=2.0)
    theta = np.asarray(jax.vmap(lambda s: evaluate(PROFILES["field"][0], p, s).theta)(jnp.asarray(t)))
    ha = ha0 + OMEGA_EARTH * t
    _, el = erfa.hd2ae(ha, dec, LAT)
    el_app = el + np.asarray(refraction(jnp.asarray(el), 700.0, 2.0))
    f_n = -np.unwrap(erfa.hd2pa(ha, dec, LAT)) - el_app
    assert np.max(np.abs(theta - (f_n - f_n[0]))) < 1e-9
