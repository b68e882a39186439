"""A campaign's layout: its directory's file names, its variables, how it is cut into chunks.

    DIR/campaign.json          MANIFEST: the spec, its hash, the chunk layout (written first)
    DIR/chunks/chunk_00042.nc  chunk_path(DIR, 42): one finished chunk, NetCDF
    DIR/results.nc             RESULTS: every scenario, METRICS and STATES as variables
    DIR/margins.nc             MARGINS: the margin search's results (merged into results.nc)
    DIR/summary.json           SUMMARY

Chunk c holds scenarios c*chunk_size ... (chunk_ids); the automatic lanes (`lanes = 0`) come from n
and the devices (auto_lanes), the automatic chunk size from n, the devices and the available
memory (auto_chunk_size). This module imports nothing of the campaign package (a spec
here is anything with `n` and `chunk_size`), so every other module of it can import this one.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from ..metrics import REQUIREMENT_PTV_ARCSEC, REQUIREMENT_RMS_ARCSEC

MANIFEST = "campaign.json"
CHUNKS = "chunks"
RESULTS = "results.nc"
MARGINS = "margins.nc"  # the margin search's results (jaxsim.campaign.margins), reused on resume
SUMMARY = "summary.json"
FORMAT = "derot-campaign"
FORMAT_VERSION = 1
ENGINE = "netcdf4"

LANES_MAX = 512  # auto lanes on CPU: the widest block (the per-call overhead per tick is amortised: docs/campaigns.md)
LANES_FULL = 128  # ... and at least this wide once n fills such a block per device (12 % slower per step than 512)
LANES_MAX_GPU = 4096  # on a GPU a tick costs kernel launches whatever the width: wide blocks
MIN_CHUNKS = 8  # auto chunk size: at least this many chunks (checkpoint granularity) ...
MAX_CHUNK = 4096  # ... and at most this many scenarios per chunk
BYTES_PER_SCENARIO = 64 * 1024  # per scenario of a chunk: ~30x the ~2 kB of XLA buffers a lane needs (measured,
# docs/campaigns.md) plus the chunk's result arrays
MEMORY_FRACTION = 0.25  # of the available memory a chunk may use
DEFAULT_AVAILABLE = 2 * 1024**3  # assumed when the available memory cannot be read

# The bodies judged against the requirement and the terms of the error budget (jaxsim.simulate.ERROR_SIGNALS).
JUDGED_ON = "cryostat"
BODIES = {"cryostat": "the cryostat (GC: gear wheel + instrument vessel) against the ground",
          "cold_structure": "the cold structure (I: the optics' carrier inside the cryostat) against the ground"}
BUDGET_TERMS = ("servo", "support_twist", "cold_deflection", "graduation", "sensor_noise")

METRICS = {  # name -> (unit, meaning); every one a variable of the results
    **{f"{body}_{stat}": ("arcsec", text.format(body=where)) for body, where in BODIES.items() for stat, text in (
        ("rms", "rms about the exposure mean of the preset track minus {body} (the part that turns the image "
                "during the exposure; seed 3.1)"),
        ("ptv", "peak-to-valley of the preset track minus {body} over the exposure"),
        ("mean", "mean of the preset track minus {body}: a static orientation offset, reported, not judged"),
        ("max_abs", "max |preset track minus {body}| over the exposure"))},
    **{f"budget_{term}_{stat}": ("arcsec", f"{what} of the budget term {term} over the exposure (jaxsim.simulate."
                                           "ERROR_SIGNALS)")
       for term in BUDGET_TERMS for stat, what in (("rms", "rms about the exposure mean"), ("ptv", "peak-to-valley"))},
    "encoder_rms": ("arcsec", "rms of the encoder error theta_ref - band encoder over the exposure (what the loop "
                              "servoes to its noise; a diagnostic, not judged)"),
    "encoder_ptv": ("arcsec", "peak-to-valley of the encoder error over the exposure"),
    "encoder_max_abs": ("arcsec", "max |encoder error| over the exposure"),
    "encoder_mean": ("arcsec", "mean encoder error over the exposure"),
    "track_rms": ("arcsec", "rms of the preset-track error: preset track minus true field rotation, both from the "
                            "exposure start (pointing error, start delay; jaxsim.trajectory.commanded_minus_true_field)"),
    "track_ptv": ("arcsec", "peak-to-valley of the preset-track error"),
    "track_max_abs": ("arcsec", "max |preset-track error|"),
    "sky_rms_bound": ("arcsec", "cryostat_rms + track_rms: bound of the rms of the image rotation against the sky"),
    "sky_ptv_bound": ("arcsec", "cryostat_ptv + track_ptv: bound of its peak-to-valley"),
    "requirement_ratio": ("1", "max(cryostat_rms / 2 arcsec, cryostat_ptv / 6 arcsec): the judged error against "
                               "the requirement (<= 1 passes; 1 / it is the margin factor)"),
    "settle_time": ("s", "time from the end of the slew (the start of the pre-roll without one) after which "
                         "|servo error| stays within 2 arcsec, over the pre-roll (a value near pre_roll - slew: "
                         "not settled when the exposure starts)"),
    "peak_velocity": ("deg/s", "max |true bearing velocity| over the exposure"),
    "peak_torque": ("N m", "max |motor torque command| over the exposure"),
    "saturated_fraction": ("1", "fraction of the exposure's ticks with the torque command at torque_max"),
    "min_zenith_distance": ("deg", "smallest zenith distance of the preset track (pre-roll + exposure)"),
    "max_zenith_distance": ("deg", "largest zenith distance of the preset track"),
}
MARGIN_METRICS = {  # the margin search's variables of results.nc (jaxsim.campaign.margins): name -> (unit, meaning)
    "failing_friction_factor": ("1", "the friction factor (the campaign variable: Fc, Fs, Fv together) at which the "
                                     "scenario stops meeting the requirement, searched over [1/F, F] (F: the spec's "
                                     "margin_factor_max); inf: it still passes at F, 0: it fails already at 1/F, "
                                     "NaN: not searched (or no friction to scale)"),
    "required_support_stiffness": ("N m/rad", "the smallest support (BF) stiffness k_S with which the scenario meets "
                                              "the requirement, searched over its own / 100 .. x 100; inf: none up "
                                              "to the top, NaN: not searched"),
}
STATES = {
    "simulated": "the scenario was simulated (not skipped by the zenith or altitude limit)",
    "finite": "the simulation stayed finite",
    "passed": f"simulated, finite, unflagged and {JUDGED_ON}_rms <= {REQUIREMENT_RMS_ARCSEC} arcsec, "
              f"{JUDGED_ON}_ptv <= {REQUIREMENT_PTV_ARCSEC} arcsec",
}


def chunk_path(out, index: int) -> Path:
    return Path(out) / CHUNKS / f"chunk_{index:05d}.nc"


def n_chunks(spec) -> int:
    return -(-spec.n // spec.chunk_size)


def chunk_ids(spec, chunk_index: int) -> np.ndarray:
    """The scenario numbers of chunk `chunk_index` (the spec's chunk_size resolved)."""
    if spec.chunk_size <= 0:
        raise ValueError("chunk_size must be resolved first (resolve_layout)")
    if not 0 <= chunk_index < n_chunks(spec):
        raise IndexError(f"chunk {chunk_index} out of range (the campaign has {n_chunks(spec)} chunks)")
    return np.arange(chunk_index * spec.chunk_size, min(spec.n, (chunk_index + 1) * spec.chunk_size))


def available_memory() -> int | None:
    """Available physical memory in bytes (psutil, else os.sysconf), None if unknown."""
    try:
        import psutil

        return int(psutil.virtual_memory().available)
    except (ImportError, OSError, AttributeError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def _pow2_floor(x: float) -> int:
    return 1 << max(0, int(x).bit_length() - 1) if x >= 1 else 1


def _pow2_ceil(x: int) -> int:
    return 1 << max(0, int(x) - 1).bit_length()


def auto_lanes(n: int, devices: int = 1, gpu: bool = False) -> int:
    """Scenarios per compiled call when the spec says `lanes = 0`: a power of two.

    CPU: wide enough to amortise the per-call overhead (LANES_FULL .. LANES_MAX), narrow enough that
    n makes MIN_CHUNKS chunks of one block per device (an interruption loses ~n / 8); a campaign too
    small to fill a LANES_FULL block per device gets blocks just wide enough for its scenarios
    (64 scenarios on 2 devices: 32 lanes, not a 512-lane block of padding). GPU: up to LANES_MAX_GPU.
    The lanes are part of the results' bits, so the resolved value is what campaign.json records."""
    devices = max(1, int(devices))
    small = _pow2_ceil(-(-n // devices))  # one block per device holds the campaign
    if gpu:
        return min(LANES_MAX_GPU, small)
    return min(LANES_MAX, max(_pow2_floor(n / (devices * MIN_CHUNKS)), min(LANES_FULL, small)))


def auto_chunk_size(lanes: int, n: int, devices: int = 1, available: int | None = None) -> int:
    """Scenarios per chunk: what MEMORY_FRACTION of the available memory holds, at most MAX_CHUNK and
    ~n / MIN_CHUNKS (so an interruption loses little), rounded down to a multiple of lanes x devices
    (one block per device: every device busy) but at least one such round, and at most what n needs."""
    available = available_memory() if available is None else available
    by_memory = int((available or DEFAULT_AVAILABLE) * MEMORY_FRACTION) // BYTES_PER_SCENARIO
    size = min(by_memory, MAX_CHUNK, max(1, -(-n // MIN_CHUNKS)))
    unit = lanes * max(1, devices)
    if by_memory < unit:  # not even one block per device fits: fewer blocks at a time
        unit = lanes
    size = max(unit, size // unit * unit)
    return min(size, -(-n // lanes) * lanes)
