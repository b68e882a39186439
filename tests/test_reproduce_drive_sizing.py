"""Reproduction 'drive-sizing' (seed App. A.1) and the library estimate jaxsim.sizing."""

import math

import pytest

from jaxsim.config import load_config
from jaxsim.reproduce import drive_sizing
from jaxsim.sizing import RPM, motor_torque_estimate


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    return drive_sizing.run(tmp_path_factory.mktemp("drive_sizing"), quick=True)


def test_writes_the_figure(result):
    (path,) = result.figures
    assert path.suffix == ".png" and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_every_compared_row_passes(result):
    compared = [r for r in result.rows if r.passed is not None]
    assert len(compared) >= 12
    assert all(r.passed for r in compared), "\n" + result.table()


def test_seed_chain_by_hand():
    # App. A.1 with its own numbers, computed independently of jaxsim.sizing.
    i_g, i_hd = 471 / 17, 160
    t_f = 1700 / (i_g * i_hd)
    alpha = RPM * i_g * i_hd / 5.0
    t_tm = 2.5 * (t_f + 7e-4 * alpha) / 0.57
    e = motor_torque_estimate(load_config("micado"), inertia=7e-4)
    assert e.friction_motor == pytest.approx(t_f, rel=1e-12)
    assert e.acceleration == pytest.approx(alpha, rel=1e-12)
    assert e.required_torque == pytest.approx(t_tm, rel=1e-12)
    assert round(t_f, 2) == 0.38 and round(alpha, 2) == 92.84 and round(e.motor_torque, 1) == 0.8
    assert round(e.required_torque) == 2


def test_inertia_from_the_configuration():
    cfg = load_config("micado")
    e = motor_torque_estimate(cfg)
    n = (471 / 17) * 160
    bearing_side = cfg.value("load", "inertia") + cfg.value("cold_structure", "inertia")
    assert e.inertia_bearing_side == pytest.approx(bearing_side / n**2, rel=1e-12)
    assert e.inertia_drive == pytest.approx(2.05e-4 + 4.13e-5, rel=1e-12)
    no_drive = motor_torque_estimate(cfg, include_drive=False)
    assert no_drive.inertia == pytest.approx(e.inertia - e.inertia_drive, rel=1e-12)
    # Linear in the friction and the safety factor; the efficiency divides.
    assert motor_torque_estimate(cfg, safety_factor=5.0).required_torque == pytest.approx(2 * e.required_torque)
    assert motor_torque_estimate(cfg, hd_efficiency=1.0).motor_torque == pytest.approx(e.load_torque)


def test_test_stand_and_refusals():
    e = motor_torque_estimate(load_config("test_stand"))
    assert e.friction_motor == pytest.approx(660 / (148 / 12 * 160), rel=1e-12)
    assert e.required_torque < load_config("test_stand").value("motor", "torque_max")
    assert math.isfinite(e.required_torque)
    with pytest.raises(ValueError, match="transmission"):
        motor_torque_estimate(load_config("emps"))
    with pytest.raises(ValueError, match="efficiency"):
        motor_torque_estimate(load_config("micado"), hd_efficiency=0.0)
