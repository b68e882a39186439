"""Band-encoder reading error periodic in bearing angle (graduation, eccentricity;
seed 5: arcsec-level with two scanning heads, ~0.3 arcsec with six).

    e(theta) = sum_k a_k cos(k m theta) + b_k sin(k m theta),  k = 1..4, m = `order`

added to the band-encoder reading only: the bearing itself is not moved, but the
position loop then servoes the bearing to the wrong angle. `order` m = 1 gives the eccentricity-like
harmonics of one turn; a large m the graduation's shorter periods (2 pi / m rad), the ones an exposure's
small turn (~0.01 rad) can see.
"""

from .base import Effect, Param, fourier

_K = 4


class EncoderError(Effect):
    name = "encoder_error"
    summary = "band-encoder reading error periodic in bearing angle"
    parameters = {
        "cos": Param((0.0,) * _K, "rad", "cos harmonics k = 1..K of the reading error"),
        "sin": Param((0.0,) * _K, "rad", "sin harmonics k = 1..K of the reading error"),
        "order": Param(1.0, "1", "base order m: harmonic k is k m times per turn", (1.0, 1.0e6)),
    }
    fit_free = ("cos", "sin")  # linear in the harmonics; the order is a choice of the model, not fitted
    fit_polar = ()

    def encoder_error(self, p, ctx):
        return fourier(p["order"] * ctx.theta, p["cos"], p["sin"])
