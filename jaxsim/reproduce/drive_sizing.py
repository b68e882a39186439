"""Motor torque estimate of seed Appendix A.1, from the configuration (jaxsim.sizing).

App. A.1 sizes one drive motor of the MICADO derotator: the nominal bearing's starting
friction 1700 N m brought to the motor through the gear (I_G = 471/17 = 27.71) and the
Harmonic Drive (I_HD = 160), plus the torque to accelerate the inertia from rest to 1 rpm at
the bearing in 5 s, over the HD efficiency 57 %, times a safety factor 2.5: T_TM = 2 N m.

`jaxsim.sizing.motor_torque_estimate` computes the same chain from a configuration. On
`micado` every input but the inertia is the seed's by construction of the configuration;
the inertia J_T is where ours differs: the configuration gives J_C + J_G (bearing side) =
2.88e-4 kg m^2 at the motor, as the seed's terms, and we add the motor rotor and wave
generator (2.46e-4, the motor accelerates them too) -> 5.35e-4; the seed prints J_T = 7e-4,
more than the sum of its own printed terms (2.9e-4), without saying what makes up the rest.
The chain is therefore also evaluated with the seed's J_T, which reproduces its numbers to
their printed digits. `test_stand` (no seed counterpart) gets the same estimate with its
own friction (660 N m starting), gear (148/12) and inertias.
"""

from __future__ import annotations

from pathlib import Path

from . import Result, Row

NAME = "drive-sizing"
TITLE = "Motor torque estimate (App. A.1) from the configuration"
SEED = "seed App. A.1"

# Seed App. A.1 as printed.
SEED_A1 = {
    "gear_ratio": 27.71, "friction_bearing": 1700.0, "friction_motor": 0.38, "bearing_speed": 0.1047,
    "motor_speed": 464.22, "motor_speed_rpm": 4433.0, "acceleration": 92.84, "inertia_bearing_side": 2.5e-4 + 3.8e-5,
    "inertia": 7e-4, "accel_torque": 0.06, "load_torque": 0.45, "motor_torque": 0.8, "required_torque": 2.0,
}
SEED_T_AV = 73.0  # N m, HD average output torque (App. A.1, after eq. 83)
HD_PERMISSIBLE_AVERAGE = 108.0  # N m, HFUC-25-160 T_A as printed in App. A.1


def run(out_dir: Path, quick: bool = False) -> Result:
    from jaxsim.config import load_config
    from jaxsim.sizing import motor_torque_estimate

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    micado_cfg, stand_cfg = load_config("micado"), load_config("test_stand")
    ours = motor_torque_estimate(micado_cfg)
    seed_j = motor_torque_estimate(micado_cfg, inertia=SEED_A1["inertia"])
    stand = motor_torque_estimate(stand_cfg)
    s = SEED_A1

    def rel(x, ref, tol):
        return abs(x / ref - 1) <= tol

    rows = [
        Row("micado: I_G = Z_G / Z_P", ours.gear_ratio, s["gear_ratio"], "1", "within 0.05 %",
            rel(ours.gear_ratio, s["gear_ratio"], 5e-4)),
        Row("micado: T_FG starting friction (config)", ours.friction_bearing, s["friction_bearing"], "N m", "equal",
            ours.friction_bearing == s["friction_bearing"]),
        Row("micado: T_F = T_FG / (I_G I_HD)", ours.friction_motor, s["friction_motor"], "N m",
            "within 0.005 (printed)", abs(ours.friction_motor - s["friction_motor"]) <= 0.005),
        Row("micado: omega_HD (1 rpm at the bearing)", ours.motor_speed, s["motor_speed"], "rad/s", "within 0.1 %",
            rel(ours.motor_speed, s["motor_speed"], 1e-3)),
        Row("  in rpm", ours.motor_speed_rpm, s["motor_speed_rpm"], "rpm", "within 0.1 %",
            rel(ours.motor_speed_rpm, s["motor_speed_rpm"], 1e-3)),
        Row("micado: alpha (0 -> omega_HD in 5 s)", ours.acceleration, s["acceleration"], "rad/s^2", "within 0.1 %",
            rel(ours.acceleration, s["acceleration"], 1e-3)),
        Row("micado: J_C + J_G at the motor (config)", ours.inertia_bearing_side, s["inertia_bearing_side"], "kg m^2",
            "within 2 %", rel(ours.inertia_bearing_side, s["inertia_bearing_side"], 0.02)),
        Row("micado: J_T (+ pinion, motor rotor, HD)", ours.inertia, s["inertia"], "kg m^2",
            "– (seed's terms sum 2.9e-4)", None),
        Row("micado: T_a = J_T alpha", ours.accel_torque, s["accel_torque"], "N m", "– (follows J_T)", None),
        Row("micado: T_F + T_a", ours.load_torque, s["load_torque"], "N m", "– (follows J_T)", None),
        Row("micado: T_M = (T_F + T_a) / 0.57", ours.motor_torque, s["motor_torque"], "N m",
            "0.75-0.85 (1 digit)", 0.75 <= ours.motor_torque < 0.85),
        Row("micado: T_TM = 2.5 T_M (required)", ours.required_torque, s["required_torque"], "N m",
            "within 7 % (T_M 1 digit)", rel(ours.required_torque, s["required_torque"], 0.07)),
        Row("micado, seed's J_T = 7e-4: T_a", seed_j.accel_torque, s["accel_torque"], "N m",
            "within 0.005 (printed)", abs(seed_j.accel_torque - s["accel_torque"]) <= 0.005),
        Row("  T_F + T_a", seed_j.load_torque, s["load_torque"], "N m", "within 0.005 (printed)",
            abs(seed_j.load_torque - s["load_torque"]) <= 0.005),
        Row("  T_M", seed_j.motor_torque, s["motor_torque"], "N m", "within 0.05 (printed)",
            abs(seed_j.motor_torque - s["motor_torque"]) <= 0.05),
        Row("  T_TM", seed_j.required_torque, s["required_torque"], "N m", "within 2 %",
            rel(seed_j.required_torque, s["required_torque"], 0.02)),
        Row("micado: HD output torque (T_F + T_a) I_HD", ours.hd_output_torque, SEED_T_AV, "N m",
            "within 10 % (T_AV, our reading)", rel(ours.hd_output_torque, SEED_T_AV, 0.10)),
        Row("  below the HFUC-25 permissible average", ours.hd_output_torque, HD_PERMISSIBLE_AVERAGE, "N m",
            "< 108 N m", ours.hd_output_torque < HD_PERMISSIBLE_AVERAGE),
        Row("micado: config torque_max", micado_cfg.value("motor", "torque_max"), s["required_torque"], "N m",
            ">= our T_TM", micado_cfg.value("motor", "torque_max") >= ours.required_torque),
        Row("test_stand: T_F (660 N m / 1973)", stand.friction_motor, "–", "N m", "–", None),
        Row("test_stand: J_T / T_a", f"{stand.inertia:.3g} / {stand.accel_torque:.3g}", "–", "kg m^2 / N m", "–", None),
        Row("test_stand: T_TM = 2.5 (T_F + T_a) / 0.57", stand.required_torque, "–", "N m", "–", None),
        Row("test_stand: config torque_max", stand_cfg.value("motor", "torque_max"), "–", "N m", ">= our T_TM",
            stand_cfg.value("motor", "torque_max") >= stand.required_torque),
    ]
    path = out_dir / "drive_sizing.png"
    _figure(ours, seed_j, stand, micado_cfg.value("motor", "torque_max"), stand_cfg.value("motor", "torque_max"), path)
    notes = ("App. A.1 chain: T_TM = K_S (T_FG / (I_G I_HD) + J_T alpha) / eta_HD with K_S = 2.5, eta_HD = 57 %, "
             "0 -> 1 rpm at the bearing in 5 s. Our J_T includes the motor rotor and wave generator (2.46e-4 kg m^2); "
             "the seed's J_T = 7e-4 exceeds its own printed terms (2.9e-4). The seed's T_AV = 73 N m is read here as "
             "(T_F + T_a) I_HD; its duty cycle (eq. 82) and average input speed 1241 rpm are not reproducible from "
             "the text.")
    return Result(NAME, TITLE, SEED, rows, [path], notes=notes)


def _figure(ours, seed_j, stand, max_micado, max_stand, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    s = SEED_A1

    def parts(e):
        return [e.friction_motor, e.accel_torque, e.motor_torque - e.load_torque, e.required_torque - e.motor_torque]

    seed_printed = [s["friction_motor"], s["load_torque"] - s["friction_motor"], s["motor_torque"] - s["load_torque"],
                    s["required_torque"] - s["motor_torque"]]
    bars = [("seed App. A.1 (printed)", seed_printed, None),
            ("micado, seed's J_T = 7e-4", parts(seed_j), max_micado),
            ("micado (ours, from config)", parts(ours), max_micado),
            ("test_stand (ours, from config)", parts(stand), max_stand)]
    labels = ["friction T_F", "acceleration T_a", "HD loss (1/0.57 - 1)", "safety margin (x 2.5)"]
    colors = ["C0", "C1", "C7", "C2"]
    fig, ax = plt.subplots(figsize=(9, 4.2))
    y = np.arange(len(bars))[::-1]
    for yi, (name, p, tmax) in zip(y, bars, strict=True):
        left = 0.0
        for k, (w, c) in enumerate(zip(p, colors, strict=True)):
            ax.barh(yi, w, left=left, color=c, edgecolor="k", lw=0.5, label=labels[k] if yi == y[0] else None)
            left += w
        if tmax is not None:
            ax.plot([tmax, tmax], [yi - 0.4, yi + 0.4], color="C3", lw=2,
                    label="config torque_max" if name.startswith("micado, seed") else None)
        x_text = left if tmax is None or tmax - left > 0.7 else max(left, tmax)
        ax.text(x_text + 0.04, yi, f"T_TM = {left:.2f} N m", va="center", fontsize=8)
    ax.set_yticks(y, [b[0] for b in bars])
    ax.set_xlabel("motor torque [N m]")
    ax.set_xlim(0, 4.0)
    ax.set_title("Required motor torque, seed App. A.1: T_TM = 2.5 (T_F + T_a) / 0.57")
    ax.grid(True, axis="x", alpha=0.3)
    ax.legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
