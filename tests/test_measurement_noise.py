"""The ROM and truth plants' sensor noise (plant/rom_plant.py MeasurementModel): drawn in blocks, it is the stream
and the arithmetic of one draw per measurement, with the standard deviations of the parameter set."""
import numpy as np

from flexsat.core.params import default_params
from flexsat.plant.kinematics import (quaternion_multiply, rotation_vector_to_quaternion,
                                      rotation_vectors_to_quaternions)
from flexsat.plant.rom_plant import MeasurementModel


def test_block_draws_are_the_per_measurement_stream_bit_for_bit():
    """Over 2.5 blocks: each measurement (`measure`, or `add_to` in place) equals n + 6 normals drawn for it alone
    from the same seed, scaled by the sensors' standard deviations, the attitude perturbed by the rotation of its
    three (kinematics)."""
    params = default_params()
    s = params.sensors
    noise, reference = MeasurementModel(params, seed=3), np.random.default_rng(3)
    signals = np.random.default_rng(4)
    n = 6
    for _ in range(int(2.5 * MeasurementModel.BLOCK)):
        v, q, w = signals.standard_normal(n), signals.standard_normal(4), signals.standard_normal(3)
        q /= np.linalg.norm(q)
        z = reference.standard_normal(n + 6)
        expected = (v + s.pzt_noise_std * z[:n],
                    quaternion_multiply(q, rotation_vector_to_quaternion(s.attitude_noise_std * z[n:n + 3])),
                    w + s.rate_noise_std * z[n + 3:])
        if signals.random() < 0.5:                  # half of them in place, on the outputs' layout (core/ports.py)
            rest = signals.standard_normal(4)       # tip deflections and modal coordinates: exact
            y = np.concatenate([v, q, w, rest])
            noise.add_to(y, n)
            got = (y[:n], y[n:n + 4], y[n + 4:n + 7])
            np.testing.assert_array_equal(y[n + 7:], rest)
        else:
            got = noise.measure(v, q, w)
        for part, want in zip(got, expected):
            np.testing.assert_array_equal(part, want)


def test_noise_has_the_parameter_sets_standard_deviations():
    """Sample standard deviations of 5000 measurements within 5 % (3.5 sigma of the estimate's spread: 1 %)."""
    params = default_params()
    s = params.sensors
    noise = MeasurementModel(params, seed=0)
    rows = [noise.measure(np.zeros(6), np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3)) for _ in range(5000)]
    v, q, w = (np.array(part) for part in zip(*rows))
    np.testing.assert_allclose(v.std(axis=0), s.pzt_noise_std, rtol=0.05)
    np.testing.assert_allclose((2 * q[:, 1:]).std(axis=0), s.attitude_noise_std, rtol=0.05)   # small angles
    np.testing.assert_allclose(w.std(axis=0), s.rate_noise_std, rtol=0.05)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-15)


def test_rotation_vectors_to_quaternions_is_the_scalar_function_row_by_row():
    """Bit for bit, over angles from 1e-15 to 1 rad, zero (the small-angle branch) included."""
    rng = np.random.default_rng(1)
    theta = rng.standard_normal((2000, 3)) * 10.0 ** rng.integers(-15, 1, (2000, 1))
    theta[:3] = 0.0
    theta[3] = [1e-13, 0.0, 0.0]
    np.testing.assert_array_equal(rotation_vectors_to_quaternions(theta),
                                  np.array([rotation_vector_to_quaternion(t) for t in theta]))
