"""Band-encoder reading error periodic in bearing angle (graduation, eccentricity;
seed 5: arcsec-level with two scanning heads, ~0.3 arcsec with six).

    e(theta) = sum_k a_k cos(k theta) + b_k sin(k theta)

added to the band-encoder reading only: the bearing itself is not moved, but the
position loop then servoes the bearing to the wrong angle.
"""

from .base import Effect, Param, fourier

_K = 4


class EncoderError(Effect):
    name = "encoder_error"
    summary = "band-encoder reading error periodic in bearing angle"
    parameters = {
        "cos": Param((0.0,) * _K, "rad", "cos harmonics k = 1..K of the reading error"),
        "sin": Param((0.0,) * _K, "rad", "sin harmonics k = 1..K of the reading error"),
    }

    def encoder_error(self, p, ctx):
        return fourier(ctx.theta, p["cos"], p["sin"])
