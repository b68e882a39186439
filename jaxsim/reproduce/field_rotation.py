"""Field rotation at ELT Nasmyth platform A near the zenith (seed ch. 2, 2.3.1, Fig. 14; Table 2).

Physics in `jaxsim.trajectory`: F_N = -q - a (platform A), rates and accelerations by
forward-mode autodiff in the hour angle times the sidereal rate (seed eq. 8), vectorised
over a (declination, hour angle) grid.

Figure: angle, velocity and acceleration over 12 h of hour angle for declinations a few
degrees either side of the zenith (Fig. 14's layout; the seed's curves are not in its text,
so no values are read off them), and the maximum |dF_N/dt| over the sky outside a
zenith-distance limit against the 3 deg/s requirement (Table 2).

The maximum rate for a zenith-distance limit zd has a closed form (derived in
`max_field_rotation_rate_closed_form` from the seed's eqs. 9 and 16):
    max |dF_N/dt| = omega cos(lat) sqrt(1 + 1/sin^2 zd)  ->  omega cos(lat) / sin(zd) near the zenith,
the latter being the rate at transit. It is checked three ways: the autodiff rate searched
along the zd circle, a brute-force (dec, h) grid, and the seed's own closed forms (eqs. 9,
10, 16-18, azimuth from the south) evaluated with pyerfa's azimuth and altitude.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from . import Result, Row

NAME = "field-rotation"
TITLE = "Field rotation at Nasmyth A near the zenith, and the maximum rate vs the zenith-distance limit"
SEED = "seed ch. 2, eqs. 8-18, Fig. 14; Table 2 (3 deg/s); 3.1 (1.5 deg worst case)"

DEC_OFFSETS_DEG = (-10.0, -5.0, -1.5, 1.5, 5.0, 10.0)  # dec - lat of the Fig. 14 tracks
WORST_CASE_ZD_DEG = 1.5  # seed 3.1: 120 s exposure at 1.5 deg zenith distance
EXPOSURE_S = 120.0
REQUIREMENT_DEG_S = 3.0  # seed Table 2: max. angular velocity
SEED_OMEGA_ARCSEC_S = 15.0  # seed 2.3: omega_0 = 15 arcsec/s
SEED_OMEGA2 = 1.091e-3  # seed 2.3: omega_0^2 = omega_0[rad/s] x omega_0[arcsec/s], arcsec/s^2
ARCSEC = np.pi / (180 * 3600)


def seed_closed_forms(dec, ha, lat):
    """dF_N/dt and d2F_N/dt2 from the seed's eqs. 9, 10, 16-18 (rad/s, rad/s^2).

    Altitude a and azimuth from pyerfa (hd2ae, azimuth from the north); the seed's azimuth A
    is counted from the south (A = az - 180 deg), the convention in which eqs. 9-18 hold.
    F_N = -p - a at platform A (eqs. 13-15)."""
    import erfa

    from jaxsim.trajectory import OMEGA_EARTH

    w = OMEGA_EARTH
    az, a = erfa.hd2ae(ha, dec, lat)
    A = az - np.pi
    cp = np.cos(lat)
    p_dot = w * cp * np.cos(A) / np.cos(a)  # eq. 9
    p_ddot = w**2 * (-np.sin(A) * np.sin(2 * lat) / (2 * np.cos(a))
                     - np.sin(a) * np.sin(2 * A) * cp**2 / np.cos(a) ** 2)  # eq. 10
    a_dot = -w * np.sin(A) * cp  # eq. 16
    A_dot = w * (np.sin(lat) + np.tan(a) * np.cos(A) * cp)  # eq. 18
    a_ddot = -w * A_dot * np.cos(A) * cp  # eq. 17
    return -p_dot - a_dot, -p_ddot - a_ddot


def compute(quick: bool = False) -> dict:
    import jax
    import jax.numpy as jnp

    from jaxsim.trajectory import (
        ELT_LATITUDE,
        OMEGA_EARTH,
        field_rotation_acceleration,
        field_rotation_rate,
        max_field_rotation_rate,
        max_field_rotation_rate_closed_form,
        nasmyth_field_rotation,
        zenith_distance,
    )

    lat = float(ELT_LATITUDE)
    out = {"lat": lat}
    # Fig. 14: 12 h of hour angle for declinations around the zenith, on one (dec, h) grid.
    hours = np.linspace(-6.0, 6.0, 1441 if quick else 4321)
    ha = hours * np.pi / 12
    dec = lat + np.deg2rad(np.asarray(DEC_OFFSETS_DEG))
    D, H = jnp.meshgrid(jnp.asarray(dec), jnp.asarray(ha), indexing="ij")
    tracks = jax.jit(lambda d, h: (nasmyth_field_rotation(d, h), field_rotation_rate(d, h),
                                   field_rotation_acceleration(d, h)))
    F, W, A = (np.asarray(x) for x in tracks(D, H))
    out.update(hours=hours, F=F, W=W, A=A)

    # Brute-force (dec, h) grid: max |rate| and |acceleration| outside a zenith-distance limit.
    # The limits themselves are on the declination grid, so each limit's transit point is sampled.
    grid_limits = np.array([0.5, 1.0, 1.5, 2.0, 5.0, 10.0, 20.0, 40.0])
    offsets = np.unique(np.concatenate([np.geomspace(0.2, 60.0, 60 if quick else 240), grid_limits]))
    dec_g = lat + np.deg2rad(np.concatenate([-offsets[::-1], offsets]))
    ha_g = np.linspace(-np.pi, np.pi, 4321 if quick else 14401)  # 12 h either side
    Dg, Hg = jnp.meshgrid(jnp.asarray(dec_g), jnp.asarray(ha_g), indexing="ij")
    grid = jax.jit(lambda d, h: (jnp.abs(field_rotation_rate(d, h)), jnp.abs(field_rotation_acceleration(d, h)),
                                 zenith_distance(d, h)))
    wg, ag, zg = (np.asarray(x).ravel() for x in grid(Dg, Hg))
    above = zg < np.pi / 2
    out["grid_limits"] = grid_limits
    out["grid_max_rate"] = np.array([wg[above & (zg >= np.deg2rad(z) - 1e-12)].max() for z in grid_limits])
    out["grid_max_acc"] = np.array([ag[above & (zg >= np.deg2rad(z) - 1e-12)].max() for z in grid_limits])

    # Max rate vs limit: autodiff along the zd circle, and the closed form.
    limits = np.geomspace(0.01, 60.0, 40 if quick else 120)
    circle = jax.jit(jax.vmap(lambda z: max_field_rotation_rate(z)))
    out["limits"] = limits
    out["circle_max_rate"] = np.asarray(circle(jnp.deg2rad(jnp.asarray(limits))))
    out["closed_max_rate"] = np.asarray(max_field_rotation_rate_closed_form(np.deg2rad(limits)))

    z15 = np.deg2rad(WORST_CASE_ZD_DEG)
    out["max_rate_15"] = float(max_field_rotation_rate(z15))
    out["closed_15"] = float(max_field_rotation_rate_closed_form(z15))
    out["transit_15"] = OMEGA_EARTH * np.cos(lat) / np.sin(z15)  # the near-zenith (transit) formula
    # Zenith limit at which the maximum rate reaches the 3 deg/s requirement (closed form inverted).
    wc = OMEGA_EARTH * np.cos(lat)
    wr = np.deg2rad(REQUIREMENT_DEG_S)
    z_req = float(np.arcsin(wc / np.sqrt(wr**2 - wc**2)))
    out["z_req"] = z_req
    out["rate_at_z_req"] = float(max_field_rotation_rate(z_req))

    # Worst-case exposure: the largest rotation within 120 s on the track transiting at 1.5 deg.
    t = np.arange(-1800.0, 1800.0 + 1e-9, 1.0)
    f = np.asarray(nasmyth_field_rotation(lat - z15, OMEGA_EARTH * t))
    n = int(EXPOSURE_S)
    out["exposure_rotation"] = float(np.max(np.abs(f[n:] - f[:-n])))

    # The seed's closed forms vs the autodiff rates on a grid avoiding the zenith itself.
    dec_c, ha_c = np.meshgrid(np.deg2rad(np.linspace(-85.0, 60.0, 30)), np.linspace(-2.5, 2.5, 41), indexing="ij")
    seed_w, seed_a = seed_closed_forms(dec_c, ha_c, lat)
    ours_w = np.asarray(field_rotation_rate(jnp.asarray(dec_c), jnp.asarray(ha_c)))
    ours_a = np.asarray(field_rotation_acceleration(jnp.asarray(dec_c), jnp.asarray(ha_c)))
    visible = np.asarray(zenith_distance(jnp.asarray(dec_c), jnp.asarray(ha_c))) < np.pi / 2
    out["eq_rate_dev"] = float(np.max(np.abs(seed_w - ours_w)[visible]) / np.max(np.abs(ours_w)[visible]))
    out["eq_acc_dev"] = float(np.max(np.abs(seed_a - ours_a)[visible]) / np.max(np.abs(ours_a)[visible]))
    return out


def run(out_dir: Path, quick: bool = False) -> Result:
    from jaxsim.trajectory import OMEGA_EARTH, max_field_rotation_rate_closed_form

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    r = compute(quick)
    deg = np.rad2deg
    i15 = int(np.nonzero(r["grid_limits"] == WORST_CASE_ZD_DEG)[0][0])
    circle_vs_closed = float(np.max(np.abs(r["circle_max_rate"] / r["closed_max_rate"] - 1)))
    grid_closed = r["grid_max_rate"] / np.asarray(max_field_rotation_rate_closed_form(np.deg2rad(r["grid_limits"])))
    omega_arcsec = OMEGA_EARTH / ARCSEC
    omega2 = OMEGA_EARTH * omega_arcsec
    rows = [
        Row("sidereal rate omega_0", omega_arcsec, SEED_OMEGA_ARCSEC_S, "arcsec/s", "within 0.5 % (seed rounds)",
            abs(omega_arcsec / SEED_OMEGA_ARCSEC_S - 1) <= 0.005),
        Row("omega_0^2 normalisation (rad/s x arcsec/s)", omega2, SEED_OMEGA2, "arcsec/s^2", "within 1 % (seed rounds)",
            abs(omega2 / SEED_OMEGA2 - 1) <= 0.01),
        Row("seed eqs. 9+16 vs autodiff dF_N/dt, max rel. dev.", r["eq_rate_dev"], 0.0, "1", "< 1e-9",
            r["eq_rate_dev"] < 1e-9),
        Row("seed eqs. 10+17+18 vs autodiff d2F_N/dt2, max rel.", r["eq_acc_dev"], 0.0, "1", "< 1e-9",
            r["eq_acc_dev"] < 1e-9),
        Row(f"max |dF_N/dt| for zd >= {WORST_CASE_ZD_DEG} deg (worst case)", deg(r["max_rate_15"]), REQUIREMENT_DEG_S,
            "deg/s", "<= 3 deg/s (Table 2)", deg(r["max_rate_15"]) <= REQUIREMENT_DEG_S),
        Row("  the same in arcsec/s", r["max_rate_15"] / ARCSEC, "–", "arcsec/s", "–", None),
        Row("  closed form w cos(lat) sqrt(1+1/sin^2 zd)", deg(r["closed_15"]), "–", "deg/s",
            "circle search within 1e-6", abs(r["max_rate_15"] / r["closed_15"] - 1) < 1e-6),
        Row("  near-zenith w cos(lat)/sin(zd) (transit)", deg(r["transit_15"]), "–", "deg/s",
            "within 0.1 % of max", abs(r["transit_15"] / r["closed_15"] - 1) < 1e-3),
        Row(f"  brute-force (dec, h) grid, zd >= {WORST_CASE_ZD_DEG} deg", deg(r["grid_max_rate"][i15]), "–", "deg/s",
            "within 0.5 % of max", abs(grid_closed[i15] - 1) < 5e-3),
        Row("circle search vs closed form, 0.01-60 deg", circle_vs_closed, "–", "1", "< 1e-6", circle_vs_closed < 1e-6),
        Row("grid vs closed form, 0.5-40 deg, worst", float(np.max(np.abs(grid_closed - 1))), "–", "1", "< 1 %",
            float(np.max(np.abs(grid_closed - 1))) < 0.01),
        Row("zenith limit where max rate = 3 deg/s", deg(r["z_req"]), "–", "deg", "–", None),
        Row("  max rate at that limit (circle search)", deg(r["rate_at_z_req"]), REQUIREMENT_DEG_S, "deg/s",
            "within 1e-6", abs(deg(r["rate_at_z_req"]) / REQUIREMENT_DEG_S - 1) < 1e-6),
        Row(f"max |d2F_N/dt2| for zd >= {WORST_CASE_ZD_DEG} deg (grid)", deg(r["grid_max_acc"][i15]), "–", "deg/s^2",
            "–", None),
        Row(f"largest rotation in a {EXPOSURE_S:g} s exposure, zd {WORST_CASE_ZD_DEG} deg", deg(r["exposure_rotation"]),
            "–", "deg", "–", None),
    ]
    path = out_dir / "field_rotation.png"
    _figure(r, path)
    notes = ("Fig. 14 layout: declinations lat + (" + ", ".join(f"{d:+g}" for d in DEC_OFFSETS_DEG)
             + ") deg, hour angle -6..+6 h, latitude -24.5892 deg. The seed gives no numbers for Fig. 14's curves; "
             "the maximum rate for a zenith-distance limit zd is omega cos(lat) sqrt(1 + 1/sin^2 zd) (from the "
             "seed's eqs. 9 and 16), ~ omega cos(lat)/sin(zd) near the zenith: 0.145 deg/s at the 1.5 deg worst case, "
             "so the 3 deg/s requirement holds for any limit above 0.073 deg (261 arcsec).")
    return Result(NAME, TITLE, SEED, rows, [path], notes=notes)


def _figure(r, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(12, 8.5))
    (ax_f, ax_w), (ax_a, ax_m) = axes
    by_distance = {1.5: "C3", 5.0: "C0", 10.0: "C2"}  # colour: transit zenith distance; line: side
    for k, off in enumerate(DEC_OFFSETS_DEG):
        side = "S" if off < 0 else "N"
        style = {"color": by_distance.get(abs(off), "k"), "ls": "-" if off < 0 else "--", "lw": 1.3}
        label = f"dec = lat {off:+g} deg (transit {abs(off):g} deg {side} of zenith)"
        ax_f.plot(r["hours"], np.rad2deg(r["F"][k]), label=label, **style)
        ax_w.plot(r["hours"], np.rad2deg(r["W"][k]), label=label, **style)
        ax_a.plot(r["hours"], np.rad2deg(r["A"][k]), label=label, **style)
    ax_f.set_ylabel("field rotation F_N [deg]")
    ax_f.set_title("angle (Nasmyth A, F_N = -q - a)")
    ax_w.set_ylabel("dF_N/dt [deg/s]")
    ax_w.set_title("velocity")
    ax_a.set_ylabel("d$^2$F_N/dt$^2$ [deg/s$^2$]")
    ax_a.set_title("acceleration")
    for ax in (ax_f, ax_w, ax_a):
        ax.set_xlabel("hour angle [h]")
        ax.set_xlim(-6, 6)
        ax.grid(True, alpha=0.3)
    ax_f.legend(fontsize=7, loc="best")

    deg = np.rad2deg
    ax_m.loglog(r["limits"], deg(r["closed_max_rate"]), "-", color="k", lw=1.2,
                label="closed form $\\omega\\cos\\varphi\\,\\sqrt{1+1/\\sin^2 z}$")
    ax_m.loglog(r["limits"], deg(r["circle_max_rate"]), "o", ms=3, mfc="none", color="C0",
                label="autodiff rate, max along the zd circle")
    ax_m.loglog(r["grid_limits"], deg(r["grid_max_rate"]), "s", ms=6, mfc="none", color="C2",
                label="autodiff rate, max over a (dec, h) grid")
    ax_m.axhline(REQUIREMENT_DEG_S, color="C3", ls="--", label="requirement 3 deg/s (seed Table 2)")
    ax_m.axvline(WORST_CASE_ZD_DEG, color="0.4", ls=":", label="worst case zd = 1.5 deg (seed 3.1)")
    ax_m.axvline(deg(r["z_req"]), color="C3", ls=":", lw=0.8)
    ax_m.annotate(f"{deg(r['max_rate_15']):.3f} deg/s", (WORST_CASE_ZD_DEG, deg(r["max_rate_15"])),
                  xytext=(6, 8), textcoords="offset points", fontsize=8)
    ax_m.annotate(f"3 deg/s at zd = {deg(r['z_req']):.3f} deg", (deg(r["z_req"]), REQUIREMENT_DEG_S),
                  xytext=(6, 8), textcoords="offset points", fontsize=8, color="C3")
    ax_m.set_xlabel("zenith-distance limit [deg]")
    ax_m.set_ylabel("max |dF_N/dt| outside the limit [deg/s]")
    ax_m.set_title("maximum derotation velocity vs zenith-distance limit")
    ax_m.grid(True, which="both", alpha=0.3)
    ax_m.legend(fontsize=7, loc="lower left")
    fig.suptitle("Field rotation at ELT Nasmyth A near the zenith, lat = -24.59 deg (cf. seed Fig. 14)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
