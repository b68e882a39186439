"""Field rotation at the Nasmyth platform of an alt-az telescope (physics.md §1, seed ch. 2).

For the ELT site (Cerro Armazones), a target of declination dec at hour angle h:

    altitude a:          sin a = sin(lat) sin(dec) + cos(lat) cos(dec) cos(h)
    parallactic angle q: atan2(sin h, tan(lat) cos(dec) - sin(dec) cos(h))   (ERFA hd2pa)
    Nasmyth A rotation:  F_N = -q - a         (seed eqs. 13-15, counter-clockwise positive)

The hour angle advances at the sidereal rate: h(t) = h0 + OMEGA_EARTH t. Rates and
accelerations are forward-mode derivatives in t (exact, seed eqs. 8-10, 16-18).

Branch: q is continuous along every track above the horizon if the atan2 branch cut
is put where the track cannot go: at +-pi for targets transiting south of the zenith
(q = 0 at transit), at 0 for targets transiting north of it (q = pi at transit;
the ELT is at lat < 0). So F_N never jumps by 2 pi within a track.

The derotator command: the instrument turns with the field, so the bearing
reference is theta_ref(t) = F_N(t) - F_N(0) (+ an offset), counter-clockwise positive.
"""

from __future__ import annotations

import jax.numpy as jnp

# ELT, Cerro Armazones (physics.md §1).
ELT_LATITUDE = jnp.deg2rad(-24.5892)  # rad
ELT_LONGITUDE = jnp.deg2rad(-70.1917)  # rad (east positive); not needed for hour-angle tracks
ELT_HEIGHT = 3046.0  # m
OMEGA_EARTH = 7.292115e-5  # rad/s, sidereal rate (IERS)


def altitude(dec, ha, lat=ELT_LATITUDE):
    """True altitude, rad (ERFA hd2ae's el)."""
    s = jnp.sin(lat) * jnp.sin(dec) + jnp.cos(lat) * jnp.cos(dec) * jnp.cos(ha)
    return jnp.arcsin(jnp.clip(s, -1.0, 1.0))


def parallactic_angle(dec, ha, lat=ELT_LATITUDE):
    """Parallactic angle q, rad, in ERFA hd2pa's convention but on a track-continuous branch:
    in (-pi, pi] for targets transiting south of the zenith, in (0, 2 pi) north of it."""
    y = jnp.sin(ha)
    x = jnp.tan(lat) * jnp.cos(dec) - jnp.sin(dec) * jnp.cos(ha)
    north = jnp.tan(lat) * jnp.cos(dec) - jnp.sin(dec) < 0  # transits north of the zenith
    q_south = jnp.arctan2(y, x)
    q_north = jnp.arctan2(-y, -x) + jnp.pi
    return jnp.where(north, q_north, q_south)


def refraction(alt, pressure_hpa=750.0, temperature_c=10.0):
    """Atmospheric refraction R (apparent - true altitude), rad, for true altitude `alt`.

    Saemundsson (1986) inverse of Bennett's formula, scaled by pressure and
    temperature (Meeus, Astronomical Algorithms, ch. 16): accurate to ~0.1 arcmin
    above 5 deg. Defaults: ~ELT site pressure (3046 m) and a mild night."""
    h = jnp.rad2deg(alt)
    r_arcmin = 1.02 / jnp.tan(jnp.deg2rad(h + 10.3 / (h + 5.11)))
    r_arcmin = r_arcmin * (pressure_hpa / 1010.0) * (283.0 / (273.0 + temperature_c))
    return jnp.deg2rad(r_arcmin / 60.0)


def nasmyth_field_rotation(dec, ha, lat=ELT_LATITUDE, with_refraction=False, pressure_hpa=750.0,
                           temperature_c=10.0):
    """F_N = -q - a at Nasmyth platform A (MICADO), rad. With refraction the apparent altitude."""
    a = altitude(dec, ha, lat)
    if with_refraction:
        a = a + refraction(a, pressure_hpa, temperature_c)
    return -parallactic_angle(dec, ha, lat) - a


def zenith_distance(dec, ha, lat=ELT_LATITUDE):
    return jnp.pi / 2 - altitude(dec, ha, lat)
