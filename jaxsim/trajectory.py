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

Rates: `field_rotation_rate` / `field_rotation_acceleration` (forward-mode autodiff in h,
elementwise over (dec, h) grids); `max_field_rotation_rate` searches the sky outside a
zenith-distance limit, `max_field_rotation_rate_closed_form` is its exact closed form
omega cos(lat) sqrt(1 + 1/sin^2 zd) (derived from the seed's eqs. 9 and 16);
`hour_angle_declination` inverts the alt/az transform (ERFA ae2hd).

These functions compute in the dtype JAX gives: float64 once `jaxsim.enable_x64()` (or
`jaxsim.model.make_model`) has run in the process, float32 before; importing this module
switches nothing on.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp

# ELT, Cerro Armazones (physics.md §1). Python floats, not jnp arrays: importing the module
# computes nothing on a device; weakly typed, as jnp.deg2rad of a Python float is.
ELT_LATITUDE = math.radians(-24.5892)  # rad
ELT_LONGITUDE = math.radians(-70.1917)  # rad (east positive); not needed for hour-angle tracks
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
    # North branch atan2(-y, -x) + pi, from the same atan2 (the field profile evaluates this
    # every plant substep): q_south moved from (-pi, 0] to (pi, 2 pi].
    q_north = q_south + jnp.where(q_south > 0, 0.0, 2 * jnp.pi)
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
                           temperature_c=10.0, refraction_weight=None):
    """F_N = -q - a at Nasmyth platform A (MICADO), rad. With refraction the apparent altitude.

    `refraction_weight` (0 or 1, may be traced) instead of `with_refraction`: a + w R(a)."""
    a = altitude(dec, ha, lat)
    if refraction_weight is not None:
        a = a + refraction_weight * refraction(a, pressure_hpa, temperature_c)
    elif with_refraction:
        a = a + refraction(a, pressure_hpa, temperature_c)
    return -parallactic_angle(dec, ha, lat) - a


def _field_angle(sin_dec, cos_dec, sin_ha, cos_ha, lat, refraction_weight, pressure_hpa, temperature_c):
    """F_N from the sines and cosines of dec and ha (the formulas of altitude/parallactic_angle)."""
    s = jnp.sin(lat) * sin_dec + jnp.cos(lat) * cos_dec * cos_ha
    a = jnp.arcsin(jnp.clip(s, -1.0, 1.0))
    a = a + refraction_weight * refraction(a, pressure_hpa, temperature_c)
    x = jnp.tan(lat) * cos_dec - sin_dec * cos_ha
    north = jnp.tan(lat) * cos_dec - sin_dec < 0
    q_south = jnp.arctan2(sin_ha, x)
    q = jnp.where(north, q_south + jnp.where(q_south > 0, 0.0, 2 * jnp.pi), q_south)
    return -q - a


def field_track_constants(dec, ha0, lat=ELT_LATITUDE, refraction_weight=0.0, pressure_hpa=750.0,
                          temperature_c=10.0) -> dict:
    """What `field_rotation_track` needs that does not change along a track (computed once)."""
    c = {"sin_dec": jnp.sin(dec), "cos_dec": jnp.cos(dec), "sin_ha0": jnp.sin(ha0), "cos_ha0": jnp.cos(ha0),
         "lat": jnp.asarray(lat), "refraction_weight": refraction_weight, "pressure": pressure_hpa,
         "temperature": temperature_c}
    c["f_n0"] = _field_angle(c["sin_dec"], c["cos_dec"], c["sin_ha0"], c["cos_ha0"], c["lat"], refraction_weight,
                             pressure_hpa, temperature_c)
    return c


def field_rotation_track(dec, ha0, t, lat=ELT_LATITUDE, refraction_weight=0.0, pressure_hpa=750.0,
                         temperature_c=10.0, constants: dict | None = None):
    """theta(t) = F_N(dec, ha0 + OMEGA_EARTH t) - F_N(dec, ha0), rad: the field profile's angle.

    The same function as the difference of two `nasmyth_field_rotation` calls, arranged for
    the time loop: sin/cos of the hour angle by angle addition from those of ha0 and of
    OMEGA_EARTH t, and F_N(ha0) from `constants` (`field_track_constants`, computed once per
    track) when given. In a batch of scenarios sin/cos(OMEGA_EARTH t) are shared (t is), so a
    substep costs one arcsin and one atan2 per scenario: on CPU XLA evaluates those (and pow)
    as scalar calls, where it vectorises exp, sin and cos (docs/model.md, performance)."""
    c = constants if constants is not None else field_track_constants(dec, ha0, lat, refraction_weight,
                                                                       pressure_hpa, temperature_c)
    wt = OMEGA_EARTH * t
    sin_w, cos_w = jnp.sin(wt), jnp.cos(wt)
    sin_h = c["sin_ha0"] * cos_w + c["cos_ha0"] * sin_w
    cos_h = c["cos_ha0"] * cos_w - c["sin_ha0"] * sin_w
    f_n = _field_angle(c["sin_dec"], c["cos_dec"], sin_h, cos_h, c["lat"], c["refraction_weight"], c["pressure"],
                       c["temperature"])
    return f_n - c["f_n0"]


def zenith_distance(dec, ha, lat=ELT_LATITUDE):
    return jnp.pi / 2 - altitude(dec, ha, lat)


# --- rates by autodiff, the inverse transform, and the rate bound for a zenith limit -----------------


def _d_dha(f, ha):
    """Elementwise d f / d ha by forward mode (f acts elementwise on ha)."""
    return jax.jvp(f, (ha,), (jnp.ones_like(ha),))[1]


def field_rotation_rate(dec, ha, lat=ELT_LATITUDE):
    """dF_N/dt at Nasmyth A, rad/s: (dF_N/dh) OMEGA_EARTH (seed eq. 8), dF_N/dh by forward-mode
    autodiff; elementwise over broadcast arrays dec, ha. Equals the seed's closed forms
    (eqs. 9 and 16 with the azimuth counted from the south)."""
    dec, ha = jnp.broadcast_arrays(jnp.asarray(dec, float), jnp.asarray(ha, float))
    return OMEGA_EARTH * _d_dha(lambda h: nasmyth_field_rotation(dec, h, lat), ha)


def field_rotation_acceleration(dec, ha, lat=ELT_LATITUDE):
    """d2F_N/dt2 at Nasmyth A, rad/s^2 (nested forward mode; seed eqs. 10, 17)."""
    dec, ha = jnp.broadcast_arrays(jnp.asarray(dec, float), jnp.asarray(ha, float))
    return OMEGA_EARTH**2 * _d_dha(lambda h: _d_dha(lambda u: nasmyth_field_rotation(dec, u, lat), h), ha)


def hour_angle_declination(az, alt, lat=ELT_LATITUDE):
    """(hour angle, declination), rad, of the direction (az, alt): the inverse of the alt/az
    transform, azimuth from the north through the east (ERFA ae2hd's convention)."""
    sa, ca = jnp.sin(az), jnp.cos(az)
    se, ce = jnp.sin(alt), jnp.cos(alt)
    sp, cp = jnp.sin(lat), jnp.cos(lat)
    x = -ca * ce * sp + se * cp
    y = -sa * ce
    z = ca * ce * cp + se * sp
    return jnp.arctan2(y, x), jnp.arctan2(z, jnp.hypot(x, y))


def max_field_rotation_rate(zenith_limit, lat=ELT_LATITUDE, n_azimuth: int = 7200):
    """max |dF_N/dt| over the sky outside the zenith-distance limit, rad/s (autodiff rates).

    The rate magnitude at fixed zenith distance zd is largest at the limit (it falls with zd,
    see `max_field_rotation_rate_closed_form`), so the search runs along the circle zd =
    zenith_limit over `n_azimuth` azimuths. `zenith_limit` scalar, rad."""
    az = jnp.linspace(0.0, 2 * jnp.pi, n_azimuth, endpoint=False)
    ha, dec = hour_angle_declination(az, jnp.pi / 2 - zenith_limit + 0.0 * az, lat)
    return jnp.max(jnp.abs(field_rotation_rate(dec, ha, lat)))


def max_field_rotation_rate_closed_form(zenith_limit, lat=ELT_LATITUDE):
    """omega cos(lat) sqrt(1 + 1/sin^2 zd), rad/s: the exact maximum for a zenith-distance limit.

    From the seed's eqs. 9 and 16 (azimuth A from the south): dq/dt = omega cos(lat) cos A / cos a
    and da/dt = -omega cos(lat) sin A, so dF_N/dt = -(dq/dt) - (da/dt) =
    omega cos(lat) (sin A - cos A / cos a). At fixed altitude a = 90 deg - zd its largest magnitude
    over A is omega cos(lat) sqrt(1 + 1/cos^2 a), decreasing with zd; every azimuth of the circle
    is reached by some (dec, h). Near the zenith it is omega cos(lat) / sin(zd), the rate at
    transit (A = 0, da/dt = 0)."""
    return OMEGA_EARTH * jnp.cos(lat) * jnp.sqrt(1.0 + 1.0 / jnp.sin(zenith_limit) ** 2)


def pointing_error_rotation(dec, ha, d_dec, lat=ELT_LATITUDE):
    """Field-rotation error of a pointing error d_dec, seed eq. 22: F_N(dec) - F_N(dec + d_dec), rad."""
    return nasmyth_field_rotation(dec, ha, lat) - nasmyth_field_rotation(dec + d_dec, ha, lat)


def start_delay_rotation(dec, ha, delay, lat=ELT_LATITUDE):
    """Field-rotation error of a start-time delay (s), seed eq. 23: F_N(h) - F_N(h + OMEGA_EARTH delay), rad."""
    return nasmyth_field_rotation(dec, ha, lat) - nasmyth_field_rotation(dec, ha + OMEGA_EARTH * delay, lat)


def commanded_minus_true_field(dec, ha, t, pointing_error=0.0, start_delay=0.0, lat=ELT_LATITUDE):
    """Over an exposure from hour angle `ha`: the increment of the preset track (computed for
    dec + pointing_error and started start_delay late, i.e. for hour angle ha + OMEGA_EARTH
    start_delay) minus the increment of the true field rotation, rad. The derotator can only
    follow the preset track, so this adds to its tracking error on the sky."""
    h_cmd = ha + OMEGA_EARTH * start_delay
    d_cmd = dec + pointing_error
    commanded = nasmyth_field_rotation(d_cmd, h_cmd + OMEGA_EARTH * t, lat) - nasmyth_field_rotation(d_cmd, h_cmd, lat)
    true = nasmyth_field_rotation(dec, ha + OMEGA_EARTH * t, lat) - nasmyth_field_rotation(dec, ha, lat)
    return commanded - true
