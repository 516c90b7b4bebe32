"""FSR quantisation and saturation, bend and encoder noise."""

import math

import numpy as np
import pytest

from tacplan.errors import InputError
from tacplan.sim.sensors import SensorParams, TactileSensors
from tacplan.sim.tentacle import ArmReading


def _arm(force, bend=0.0, joint=0.0):
    return ArmReading(joint, bend, force, "tip" if force else "none", 0.0, 0.0, joint)


def test_fsr_quantised_to_resolution_and_saturates():
    s = TactileSensors(SensorParams(), np.random.default_rng(0))
    for f in (0.0, 0.5, 3.33, 50.0, 97.9, 150.0, 1e6):
        for _ in range(20):
            r = s.read(0.0, 0, _arm(f)).fsr_n
            assert 0.0 <= r <= 98.0
            assert abs(r * 10 - round(r * 10)) < 1e-9
    assert s.read(0.0, 0, _arm(1e6)).fsr_n == 98.0
    assert s.quantise_fsr(12.34) == pytest.approx(12.3)
    assert s.quantise_fsr(-1.0) == 0.0


def test_noise_levels():
    p = SensorParams()
    s = TactileSensors(p, np.random.default_rng(1))
    rs = [s.read(0.0, k, _arm(20.0, 0.3, 0.5)) for k in range(3000)]
    f = np.array([r.fsr_n for r in rs])
    assert f.mean() == pytest.approx(20.0, abs=0.05)
    assert f.std() == pytest.approx(p.fsr_noise_n + p.fsr_noise_frac * 20.0, rel=0.15)
    b = np.array([r.bend_rad for r in rs])
    assert b.std() == pytest.approx(p.bend_noise_rad, rel=0.1)
    j = np.array([r.joint_rad for r in rs])
    assert j.mean() == pytest.approx(0.5, abs=1e-3)
    q = 2 * math.pi / 2**15
    assert np.allclose(np.round(j / q) * q, j)


def test_noise_free_params_reproduce_the_arm():
    p = SensorParams(fsr_noise_n=0.0, fsr_noise_frac=0.0, bend_noise_rad=0.0,
                     encoder_noise_rad=0.0)
    s = TactileSensors(p, np.random.default_rng(2))
    r = s.read(1.5, 7, _arm(10.04, -0.2, 0.3))
    assert (r.t_s, r.seq, r.fsr_n, r.bend_rad) == (1.5, 7, 10.0, -0.2)
    assert r.joint_rad == pytest.approx(0.3, abs=2e-4)


def test_sensor_params_from_dict():
    assert SensorParams.from_dict({"fsr_noise_n": 0.1}).fsr_noise_n == 0.1
    with pytest.raises(InputError, match=r"\[sim.sensors\].encoder_bits = 15.5"):
        SensorParams.from_dict({"encoder_bits": 15.5})
    with pytest.raises(InputError, match=r"fsr_max_n = -1\.0: must be > 0"):
        SensorParams.from_dict({"fsr_max_n": -1})
