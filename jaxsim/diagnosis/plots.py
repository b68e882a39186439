"""Figures of the loop (PNG, matplotlib Agg): where the model fails, and the error falling."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .views import angle_spectrum, near_reversal, time_spectrum


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_channel(step, channel: str, unit: str, axis: str, path: Path) -> Path:
    """Residual of one channel against time, angle, velocity (by direction, reversals marked), and its
    spectra in time and in angle."""
    plt = _plt()
    samples = step.samples[channel]
    fig, ax = plt.subplots(2, 3, figsize=(15, 8))
    for s in samples:
        rev = near_reversal(s.t, s.v)
        ax[0, 0].plot(s.t, s.residual, lw=0.6, label=Path(s.run).stem)
        angle = np.mod(s.theta, 2 * np.pi) if axis == "rotary" else s.theta
        ax[0, 1].plot(angle, s.residual, ".", ms=1)
        ax[0, 2].plot(s.v[~rev], s.residual[~rev], ".", ms=1, color="C0")
        ax[0, 2].plot(s.v[rev], s.residual[rev], ".", ms=1, color="C3")
        f, p = time_spectrum(s.residual, s.dt)
        if f.size:
            ax[1, 0].semilogy(f, np.sqrt(p), lw=0.7)
        c, a = angle_spectrum(s.theta, s.residual, 2 * np.pi)
        if c.size:
            ax[1, 1].semilogy(c[c <= 200], a[c <= 200], lw=0.7)
    v = np.concatenate([s.v for s in samples])
    r = np.concatenate([s.residual for s in samples])
    for sign, label in ((1, "positive"), (-1, "negative")):
        sel = np.sign(v) == sign
        if sel.any():
            ax[1, 2].hist(r[sel], bins=60, alpha=0.5, label=f"{label} direction")
    ang = "bearing angle mod 2pi [rad]" if axis == "rotary" else "position [m]"
    titles = [("time [s]", f"residual [{unit}]", "against time"), (ang, f"residual [{unit}]", "against angle"),
              ("velocity [rad/s]" if axis == "rotary" else "velocity [m/s]", f"residual [{unit}]",
               "against velocity (red: within 0.5 s of a reversal)"),
              ("frequency [Hz]", f"ASD [{unit}/sqrt(Hz)]", "spectrum in time"),
              ("cycles per revolution" if axis == "rotary" else "cycles per 2 pi m", f"amplitude [{unit}]",
               "spectrum in angle (longest monotonic stretch)"),
              (f"residual [{unit}]", "samples", "by direction of motion")]
    for a_, (xl, yl, title) in zip(ax.flat, titles, strict=True):
        a_.set_xlabel(xl)
        a_.set_ylabel(yl)
        a_.set_title(title, fontsize=10)
        a_.grid(alpha=0.3)
    ax[0, 0].legend(fontsize=7)
    ax[1, 2].legend(fontsize=7)
    fig.suptitle(f"{channel} channel, {step.label}: rms {step.stats[channel].rms:.3g} {unit}, "
                 f"noise floor {step.stats[channel].noise_floor:.3g} {unit}")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def plot_steps(steps, path: Path) -> Path:
    """Each channel's residual at each step of the loop (nominal -> refit -> + effect ...)."""
    plt = _plt()
    channels = list(steps[0].stats)
    fig, ax = plt.subplots(len(channels), 2, figsize=(14, 3.2 * len(channels)), squeeze=False)
    for i, ch in enumerate(channels):
        for k, st in enumerate(steps):
            if ch not in st.samples:
                continue
            offset = 0.0
            for s in st.samples[ch]:
                ax[i, 0].plot(offset + s.t - s.t[0], s.residual, lw=0.5, color=f"C{k}",
                              label=st.label if s is st.samples[ch][0] else None)
                offset += s.t[-1] - s.t[0] + 1.0
        labels = [st.label for st in steps if ch in st.stats]
        rms = [st.stats[ch].rms for st in steps if ch in st.stats]
        floor = [st.stats[ch].noise_floor for st in steps if ch in st.stats]
        ax[i, 1].bar(labels, rms, color=[f"C{k}" for k in range(len(labels))])
        ax[i, 1].plot(labels, floor, "k--", label="noise floor")
        ax[i, 1].set_yscale("log")
        unit = steps[-1].stats[ch].unit
        ax[i, 0].set_ylabel(f"{ch} residual [{unit}]")
        ax[i, 0].set_xlabel("time, runs end to end [s]")
        ax[i, 1].set_ylabel(f"rms [{unit}]")
        ax[i, 0].legend(fontsize=7)
        ax[i, 1].legend(fontsize=7)
        for a_ in ax[i]:
            a_.grid(alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
