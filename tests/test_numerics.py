"""The start-up numerics (``sea_hil.numerics``) against SciPy, their oracle.

``expm`` is checked on the matrices a run really exponentiates (the plant's zero-order hold at
every sub-step length, the closed loops of the stability check) and on random matrices over
eleven decades of norm; ``brentq`` on the release bound's own functions and on classic hard
cases (a flat root, a jump, a root at an end, tiny values).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg
import scipy.optimize

from sea_hil.config.loading import load_config
from sea_hil.model import linear_model
from sea_hil.numerics import brentq, expm


def close(a: np.ndarray, b: np.ndarray, rtol: float = 1e-12) -> bool:
    """Equal to ``rtol`` of the matrix's largest entry (the accuracy a step of the plant needs)."""
    return bool(np.max(np.abs(a - b)) <= rtol * max(1.0, float(np.max(np.abs(b)))))


@pytest.mark.parametrize("h", [1e-6, 2.5e-4, 5e-3, 0.05, 1.0])
def test_expm_of_the_plants_zero_order_hold_matches_scipy(h):
    rig = load_config().rig
    A, B = linear_model(rig, rig.plant.friction.motor_viscous, rig.plant.friction.load_viscous)
    n, m = B.shape
    aug = np.zeros((n + m, n + m))
    aug[:n, :n], aug[:n, n:] = A * h, B * h
    assert close(expm(aug), scipy.linalg.expm(aug))


def test_expm_of_the_stability_checks_closed_loops_matches_scipy(monkeypatch):
    import sea_hil.model as model
    from sea_hil.control.stability import check_stability

    seen: list[np.ndarray] = []

    def recording(a: np.ndarray) -> np.ndarray:
        seen.append(a.copy())
        return expm(a)

    monkeypatch.setattr(model, "expm", recording)
    config = load_config()
    check_stability.cache_clear()  # memoised: run it for real
    check_stability(config)
    assert len(seen) > 10
    for a in seen:
        assert close(expm(a), scipy.linalg.expm(a)), a


@pytest.mark.parametrize("scale", [1e-8, 1e-3, 0.3, 1.0, 7.0, 60.0, 1e3])
def test_expm_of_random_matrices_matches_scipy(scale):
    rng = np.random.default_rng(int(scale * 1e3) % 2**32)
    for size in (1, 2, 5, 8):
        a = rng.standard_normal((size, size)) * scale / size
        ref = scipy.linalg.expm(a)
        assert np.allclose(expm(a), ref, rtol=1e-10, atol=1e-12 * float(np.max(np.abs(ref)))), (scale, size)


def test_expm_identities():
    assert np.array_equal(expm(np.zeros((3, 3))), np.eye(3))
    rot = expm(np.array([[0.0, -math.pi / 2], [math.pi / 2, 0.0]]))  # a quarter turn
    assert np.allclose(rot, [[0.0, -1.0], [1.0, 0.0]], atol=1e-15)
    assert np.isclose(expm(np.array([[1.0]]))[0, 0], math.e, rtol=1e-15)


def test_expm_refuses_what_it_cannot_exponentiate():
    with pytest.raises(ValueError, match="square"):
        expm(np.zeros((2, 3)))
    with pytest.raises(ValueError, match="finite"):
        expm(np.array([[math.nan]]))


CASES = [
    (lambda x: x * x - 2.0, 0.0, 2.0),
    (lambda x: math.cos(x) - x, 0.0, 1.0),
    (lambda x: x ** 5 - 1e-5, 0.0, 1.0),  # flat near the root
    (lambda x: -1.0 if x < 0.3 else 1.0, 0.0, 1.0),  # a jump, no interpolation helps
    (lambda x: math.exp(x) - 1e6, 0.0, 20.0),
    (lambda x: x, -1.0, 0.0),  # a root at an end
    (lambda x: 1e-300 * (x - 0.5), 0.0, 1.0),  # tiny values
]


@pytest.mark.parametrize("case", range(len(CASES)))
@pytest.mark.parametrize("xtol, rtol", [(2e-12, 8.881784197001252e-16), (1e-15, 1e-13)])
def test_brentq_finds_the_root_scipy_finds(case, xtol, rtol):
    f, a, b = CASES[case]
    ours = brentq(f, a, b, xtol=xtol, rtol=rtol)
    ref = scipy.optimize.brentq(f, a, b, xtol=xtol, rtol=rtol)
    assert a <= ours <= b
    assert abs(ours - ref) <= 4 * (xtol + rtol * abs(ref)), (ours, ref)


def test_brentq_on_the_release_bounds_own_problem_matches_scipy():
    from sea_hil.safety.release_bound import ReleaseModel, largest_feasible_hold, release_bound

    config = load_config()
    model = ReleaseModel.from_rig(config.rig)
    p_max = config.controller.safety.power_max
    for delay in (0.0, 0.005, 0.02):
        ours = largest_feasible_hold(model, p_max, delay)
        ref = scipy.optimize.brentq(lambda h, d=delay: release_bound(model, h, d).peak_power - p_max,
                                    0.0, model.torque_max, xtol=1e-12, rtol=1e-12)
        assert math.isclose(ours, ref, rel_tol=1e-9, abs_tol=1e-11), (delay, ours, ref)


def test_brentq_refuses_a_bracket_without_a_sign_change():
    with pytest.raises(ValueError, match="do not bracket"):
        brentq(lambda x: x * x + 1.0, -1.0, 1.0)
