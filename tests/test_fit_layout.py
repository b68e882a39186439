"""The fit coordinates' map to the parameter leaves: `fitting.leaves_and_jacobian` (written by hand, the
covariance's transformation in `parameter_report`) against the leaves `apply_layout` sets and their
central finite differences."""

import numpy as np

from jaxsim.diagnosis.fitting import Entry, apply_layout, leaves_and_jacobian

LAYOUT = (Entry("value", ("friction", "coulomb")),
          Entry("polar", ("effects", "e", "amplitude"), 1, ("effects", "e", "phase")),
          Entry("value", ("effects", "e", "gain"), 0),
          Entry("polar", ("effects", "e", "level"), None, ("effects", "e", "level_phase")))
PARAMS = {"friction": {"coulomb": np.array(230.0)},
          "effects": {"e": {"amplitude": np.zeros(3), "phase": np.zeros(3), "gain": np.ones(2),
                            "level": np.array(0.0), "level_phase": np.array(0.0)}}}


def _leaves(x, scales):
    p = apply_layout(LAYOUT, x, scales, PARAMS, np)
    e = p["effects"]["e"]
    return np.array([p["friction"]["coulomb"], e["amplitude"][1], e["phase"][1], e["gain"][0], e["level"],
                     e["level_phase"]])


def test_the_leaves_and_their_jacobian_match_the_layout_applied():
    x = np.array([1.02, -0.2, 0.7, 2.0, 0.3, 0.1])
    scales = np.array([230.0, 1.5, 0.5, 3.0, 1.0, 1.0])
    values, T = leaves_and_jacobian(LAYOUT, x, scales)
    assert np.allclose(values, _leaves(x, scales), rtol=0, atol=1e-14 * 230)
    h = 1e-6
    fd = np.stack([(_leaves(x + h * np.eye(x.size)[i], scales) - _leaves(x - h * np.eye(x.size)[i], scales)) / (2 * h)
                   for i in range(x.size)], axis=1)
    assert np.allclose(T, fd, rtol=1e-7, atol=1e-7)
    assert PARAMS["effects"]["e"]["amplitude"].tolist() == [0.0, 0.0, 0.0]  # applying the layout copies
