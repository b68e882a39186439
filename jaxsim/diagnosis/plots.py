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


def _mark_segments(ax, samples, segments: list[dict], channel: str) -> None:
    """Shade this channel's worst segments on the residual against time, in their run's colour, with their
    rank (1 = worst) above the panel; a dotted line at each so that a 10 ms segment shows on a minutes-long
    axis, and the ranks of segments too close to be told apart written together."""
    colour = {s.run: f"C{k}" for k, s in enumerate(samples)}
    mine = [(rank, seg) for rank, seg in enumerate(segments, 1) if seg["channel"] == channel and seg["run"] in colour]
    if not mine:
        return
    lo, hi = ax.get_xlim()
    close = 0.02 * (hi - lo)
    groups: list[list] = []
    for rank, seg in sorted(mine, key=lambda rs: rs[1]["t_start"] + rs[1]["t_end"]):
        c = colour[seg["run"]]
        mid = 0.5 * (seg["t_start"] + seg["t_end"])
        long = seg["t_end"] - seg["t_start"] > close
        ax.axvspan(seg["t_start"], seg["t_end"], color=c, alpha=0.08 if long else 0.3, lw=0)
        if not long:
            ax.axvline(mid, color=c, lw=0.8, alpha=0.6, ls=":")
        if groups and mid - groups[-1][-1][0] <= 2.5 * close:  # labels are wider than the spans
            groups[-1].append((mid, rank, c))
        else:
            groups.append([(mid, rank, c)])
    for g in groups:
        ax.annotate(",".join(str(r) for _, r, _ in sorted(g, key=lambda x: x[1])), (np.mean([m for m, _, _ in g]), 1.0),
                    xycoords=("data", "axes fraction"), xytext=(0, 2), textcoords="offset points", ha="center",
                    va="bottom", fontsize=7, color=g[0][2] if len(g) == 1 else "k")


def plot_channel(step, channel: str, unit: str, axis: str, path: Path, segments: list[dict] | None = None) -> Path:
    """Residual of one channel against time, angle, velocity (by direction, reversals marked), and its
    spectra in time and in angle. `segments`: the worst segments (`views.worst_segments`, any channels),
    those of this channel shaded and numbered by rank on the residual against time."""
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
    if segments:
        _mark_segments(ax[0, 0], samples, segments, channel)
        ax[0, 0].set_title("against time (shaded: worst segments, by rank)", fontsize=10, pad=14)
    ax[0, 0].legend(fontsize=7)
    ax[1, 2].legend(fontsize=7)
    fig.suptitle(f"{channel} channel, {step.label}: rms {step.stats[channel].rms:.3g} {unit}, "
                 f"noise floor {step.stats[channel].noise_floor:.3g} {unit}")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def plot_steps(steps, path: Path, title: str | None = None) -> Path:
    """Each channel's residual at each step of the loop (nominal -> refit -> + effect ...), left; right,
    its rms at each step against the noise floor: log axis in the channel's unit, each bar rising from
    (or falling to) that step's noise floor, the floor drawn as a line, the ratio written on the bar."""
    plt = _plt()
    channels = list(dict.fromkeys(ch for st in steps for ch in st.stats))
    fig, ax = plt.subplots(len(channels), 2, figsize=(14, 3.4 * len(channels) + 0.8), squeeze=False,
                           gridspec_kw={"width_ratios": [2.2, 1]})
    for i, ch in enumerate(channels):
        unit = next(st.stats[ch].unit for st in steps if ch in st.stats)
        for k, st in enumerate(steps):
            if ch not in st.samples:
                continue
            offset = 0.0
            for s in st.samples[ch]:
                ax[i, 0].plot(offset + s.t - s.t[0], s.residual, lw=0.5, color=f"C{k}",
                              label=st.label if s is st.samples[ch][0] else None)
                offset += s.t[-1] - s.t[0] + 1.0
        shown = [(k, st) for k, st in enumerate(steps) if ch in st.stats]
        x = np.arange(len(shown))
        rms = np.array([st.stats[ch].rms for _, st in shown])
        floor = np.array([st.stats[ch].noise_floor for _, st in shown])
        b = ax[i, 1]
        # Bars from the floor (the meaningful baseline: what no model could explain) to the rms.
        b.bar(x, rms - floor, bottom=floor, width=0.6, color=[f"C{k}" for k, _ in shown], alpha=0.85)
        for j in range(len(shown)):
            b.hlines(floor[j], x[j] - 0.4, x[j] + 0.4, colors="k", linestyles="--", lw=1.2,
                     label="noise floor" if j == 0 else None)
            b.annotate(f"{rms[j] / floor[j]:#.3g}x floor" if floor[j] > 0 else "", (x[j], max(rms[j], floor[j])),
                       textcoords="offset points", xytext=(0, 3), ha="center", fontsize=8)
        b.set_yscale("log")
        lo, hi = min(rms.min(), floor.min()), max(rms.max(), floor.max())
        b.set_ylim(lo / 2, hi * 3)
        b.set_xticks(x, [st.label for _, st in shown], fontsize=8)
        b.set_ylabel(f"{ch} rms [{unit}]")
        b.set_title(f"{ch}: rms at each step against the noise floor", fontsize=10)
        ax[i, 0].set_ylabel(f"{ch} residual [{unit}]")
        ax[i, 0].set_xlabel("time, runs end to end [s]")
        ax[i, 0].set_title(f"{ch}: residual (measured - predicted) at each step", fontsize=10)
        ax[i, 0].legend(fontsize=7)
        b.legend(fontsize=7, loc="upper right")
        for a_ in ax[i]:
            a_.grid(alpha=0.3)
    labels = " -> ".join(st.label for st in steps)
    fig.suptitle((title + "\n" if title else "") + f"residual per channel at each step of the fit ({labels})",
                 fontsize=11)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
