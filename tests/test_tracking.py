"""Coordinated-turn model, measurement model and the Kalman filter bank (Sec. V-A)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import quad_vec
from scipy.linalg import expm

from controllers.tracking import (
    KalmanFilterBank,
    Measurement,
    MeasurementModel,
    coordinated_turn,
    information_update,
    joseph_update,
)


def ct_generator(omega):
    A = np.zeros((4, 4))
    A[0, 2] = A[1, 3] = 1.0
    A[2, 3] = -omega
    A[3, 2] = omega
    return A


def noise_integral(omega, T, S):
    """S * int_0^T e^{At} G G^T e^{A^T t} dt, G = [0; I], by adaptive quadrature."""
    A = ct_generator(omega)
    G = np.vstack((np.zeros((2, 2)), np.eye(2)))

    def integrand(t):
        E = expm(A * t) @ G
        return E @ E.T

    val, _ = quad_vec(integrand, 0.0, T, epsabs=1e-16, epsrel=1e-12)
    return S * val


@pytest.mark.parametrize("omega", [2.0, -2.0, 1e-6, 0.0])
@pytest.mark.parametrize("T", [3e-3, 0.5])
def test_transition_matches_matrix_exponential(omega, T):
    F, _ = coordinated_turn(omega, T, 3e-2)
    np.testing.assert_allclose(F, expm(ct_generator(omega) * T), rtol=0, atol=1e-14)


@pytest.mark.parametrize("omega", [2.0, -2.0, 1e-6, 0.0])
@pytest.mark.parametrize("T", [3e-3, 0.5])
def test_process_noise_matches_noise_integral(omega, T):
    S = 3e-2
    _, Q = coordinated_turn(omega, T, S)
    ref = noise_integral(omega, T, S)
    np.testing.assert_allclose(Q, ref, rtol=1e-9, atol=1e-12 * np.abs(ref).max())


def test_printed_matrix_is_wrong_and_ours_is_a_rotation():
    # The paper prints F14 = F23 = -sin(wT)/w and F43 = -F34 = cos(wT) (docs/maths.md, erratum):
    # its velocity block is not a rotation.  Ours is.
    omega, T = -2.0, 0.3
    F, _ = coordinated_turn(omega, T, 0.0)
    V = F[2:, 2:]
    np.testing.assert_allclose(V @ V.T, np.eye(2), atol=1e-14)
    printed = F.copy()
    printed[0, 3] = printed[1, 2] = -np.sin(omega * T) / omega
    printed[3, 2] = np.cos(omega * T)
    printed[2, 3] = -np.cos(omega * T)
    assert not np.allclose(printed, expm(ct_generator(omega) * T))


@given(st.floats(-1e-3, 1e-3, allow_nan=False))
def test_small_turn_rates_are_continuous(omega):
    F0, Q0 = coordinated_turn(0.0, 3e-3, 3e-2)
    F, Q = coordinated_turn(omega, 3e-3, 3e-2)
    # every entry moves by at most |omega| T (the rotation angle)
    assert np.abs(F - F0).max() <= abs(omega) * 3e-3 * (1 + 1e-9)
    assert np.abs(Q - Q0).max() <= 1e-12


@pytest.mark.parametrize(
    ("field", "value"), [("T", 0.0), ("T", -1.0), ("S", -1e-3), ("omega", np.nan)]
)
def test_bad_model_parameters_are_rejected(field, value):
    args = {"omega": -2.0, "T": 3e-3, "S": 3e-2}
    args[field] = value
    with pytest.raises(ValueError, match=field):
        coordinated_turn(**args)


def paper_model():
    return MeasurementModel(
        H=np.eye(4), M_R=np.diag([10.0, 10.0, 1.0, 1.0]), eta=[0.5, 0.6, 0.7], radii=[0.5, 0.6, 0.7]
    )


def test_sensing_condition_and_covariance():
    model = paper_model()
    sensors = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 0.69]])
    assert model.in_range(sensors, [0.0, 0.0]).tolist() == [True, False, True]
    assert model.in_range(sensors, [0.5, 0.0]).tolist() == [True, True, False]
    np.testing.assert_allclose(model.covariance(1, 0.4), 0.6 * 0.4 * np.diag([10, 10, 1, 1]))
    # floored at min_distance so R stays positive definite on top of a target
    np.testing.assert_allclose(model.covariance(0, 0.0), 0.5 * 1e-2 * np.diag([10, 10, 1, 1]))


def textbook_kalman(x, P, F, Q, zs, Hs, Rs):
    """Independent reference: the plain (non-Joseph) Kalman filter, one measurement at a time."""
    x = F @ x
    P = F @ P @ F.T + Q
    for z, H, R in zip(zs, Hs, Rs, strict=True):
        S = H @ P @ H.T + R
        K = P @ H.T @ np.linalg.inv(S)
        x = x + K @ (z - H @ x)
        P = (np.eye(4) - K @ H) @ P
    return x, P


def test_filter_bank_matches_textbook_filter_on_recorded_sequence():
    rng = np.random.default_rng(7)
    model = paper_model()
    F, Q = coordinated_turn(-2.0, 3e-3, 3e-2)
    x0 = [np.array([0.2, -0.1, 0.4, 0.0]), np.array([-0.5, 0.3, 0.0, 0.4])]
    P0 = [np.diag([0.04, 0.04, 0.09, 0.09])] * 2
    for mode in ("reported", "predicted", "rms"):
        bank = KalmanFilterBank([F, F], [Q, Q], model, x0, P0, distance_mode=mode)
        refs = [(x.copy(), p.copy()) for x, p in zip(x0, P0, strict=True)]
        truth = np.array(x0)
        for k in range(60):
            sensors = rng.uniform(-1, 1, size=(3, 2))
            truth = np.array([F @ t for t in truth])
            # varying sensor sets: none, one, several robots per target
            ms = []
            for n in range(2):
                for i in range(3):
                    if (k + n + i) % 3 == 0 or (k % 7 == 0 and i == 0):
                        true_d = float(np.linalg.norm(sensors[i] - truth[n, :2]))
                        z = model.sample(rng, truth[n], i, true_d)
                        ms.append(Measurement(n, i, z, distance=true_d))
            for n in range(2):
                x, P = refs[n]
                xp = F @ x
                Pp = F @ P @ F.T + Q
                mine = sorted((m for m in ms if m.target == n), key=lambda m: m.robot)
                Rs = []
                for m in mine:
                    d = np.linalg.norm(sensors[m.robot] - xp[:2])
                    if mode == "reported":
                        d = m.distance
                    if mode == "rms":
                        d = np.sqrt(d * d + Pp[0, 0] + Pp[1, 1])
                    Rs.append(model.covariance(m.robot, d))
                refs[n] = textbook_kalman(
                    x, P, F, Q, [m.z for m in mine], [np.eye(4)] * len(mine), Rs
                )
            bank.step(sensors, ms)
            for n in range(2):
                np.testing.assert_allclose(bank.estimates[n].x, refs[n][0], rtol=1e-9, atol=1e-11)
                np.testing.assert_allclose(bank.estimates[n].P, refs[n][1], rtol=1e-7, atol=1e-12)


def test_no_measurement_means_prediction_only():
    model = paper_model()
    F, Q = coordinated_turn(-2.0, 3e-3, 3e-2)
    x0, P0 = np.array([0.1, 0.2, 0.3, 0.4]), np.eye(4) * 0.01
    bank = KalmanFilterBank([F], [Q], model, [x0], [P0])
    bank.step(np.zeros((3, 2)), [])
    np.testing.assert_allclose(bank.estimates[0].x, F @ x0)
    np.testing.assert_allclose(bank.estimates[0].P, F @ P0 @ F.T + Q, rtol=1e-12, atol=1e-18)
    assert bank.estimates[0].measured_by == ()


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_covariance_stays_symmetric_positive_definite(seed):
    rng = np.random.default_rng(seed)
    model = MeasurementModel(
        np.eye(4), np.diag([10.0, 10.0, 1.0, 1.0]), [0.5], [0.5], min_distance=1e-6
    )
    F, Q = coordinated_turn(-2.0, 3e-3, 3e-2)
    bank = KalmanFilterBank(
        [F], [Q], model, [np.zeros(4)], [np.eye(4) * 1e-8], distance_mode="predicted"
    )
    for _ in range(200):
        z = rng.normal(size=4) * 1e-3
        bank.step(np.zeros((1, 2)), [Measurement(0, 0, z)])
        P = bank.estimates[0].P
        assert np.array_equal(P, P.T)
        assert np.linalg.eigvalsh(P).min() > 0


def test_reported_distance_mode_needs_the_distance():
    F, Q = coordinated_turn(-2.0, 3e-3, 3e-2)
    bank = KalmanFilterBank([F], [Q], paper_model(), [np.zeros(4)], [np.eye(4)])
    assert bank.distance_mode == "reported"
    with pytest.raises(ValueError, match="robots \\[1\\] carry no distance"):
        bank.step(np.zeros((3, 2)), [Measurement(0, 1, np.zeros(4))])


def test_filter_rejects_unknown_robot_and_bad_prior():
    model = paper_model()
    F, Q = coordinated_turn(-2.0, 3e-3, 3e-2)
    bank = KalmanFilterBank([F], [Q], model, [np.zeros(4)], [np.eye(4)])
    with pytest.raises(ValueError, match="robot"):
        bank.step(np.zeros((3, 2)), [Measurement(0, 5, np.zeros(4))])
    with pytest.raises(ValueError, match="positive definite"):
        KalmanFilterBank([F], [Q], model, [np.zeros(4)], [-np.eye(4)])


# --------------------------------------------------------------------------- bad measurements


def one_target_bank():
    model = paper_model()
    F, Q = coordinated_turn(-2.0, 3e-3, 3e-2)
    x0, P0 = np.array([0.1, 0.2, 0.3, 0.4]), np.eye(4) * 0.01
    # measurements here carry no range: R from the predicted distance
    return KalmanFilterBank([F, F], [Q, Q], model, [x0, -x0], [P0, P0], distance_mode="predicted")


@settings(max_examples=40, deadline=None)
@given(
    st.integers(0, 2**32 - 1),
    st.lists(st.sampled_from([np.nan, np.inf, -np.inf]), min_size=1, max_size=4),
)
def test_non_finite_measurements_are_skipped_and_counted(seed, bad_values):
    """Issue 12: one NaN/inf sample used to make the estimate NaN for good.  A measurement
    with a non-finite entry is skipped (the filter behaves exactly as if it had not been
    taken: a twin bank that never saw it agrees bit for bit), the others are fused, and
    ``rejected_measurements`` counts it."""
    rng = np.random.default_rng(seed)
    bank, twin = one_target_bank(), one_target_bank()
    rejected = 0
    for k in range(30):
        sensors = rng.uniform(-1, 1, size=(3, 2))
        good = [Measurement(n, i, rng.normal(size=4) * 0.1) for n in range(2) for i in range(3)]
        good = [m for m in good if rng.random() < 0.5]
        bad = []
        if k % 3 == 0:
            z = rng.normal(size=4)
            z[rng.integers(0, 4, len(bad_values))] = bad_values
            bad.append(Measurement(int(rng.integers(0, 2)), int(rng.integers(0, 3)), z))
        mixed = good + bad
        rng.shuffle(mixed)
        bank.step(sensors, mixed)
        twin.step(sensors, good)
        rejected += len(bad)
        assert bank.rejected_measurements == rejected
        for a, b in zip(bank.estimates, twin.estimates, strict=True):
            np.testing.assert_array_equal(a.x, b.x)
            np.testing.assert_array_equal(a.P, b.P)
            assert a.measured_by == b.measured_by
            assert np.isfinite(a.x).all() and np.isfinite(a.P).all()
    assert twin.rejected_measurements == 0


def test_only_measurement_non_finite_means_prediction_only():
    bank = one_target_bank()
    bank.predict()
    x_pred = [e.x.copy() for e in bank.estimates]
    bank.correct(np.zeros((3, 2)), [Measurement(0, 1, np.array([np.nan, 0.0, 0.0, 0.0]))])
    np.testing.assert_array_equal(bank.estimates[0].x, x_pred[0])
    assert bank.estimates[0].measured_by == () and bank.rejected_measurements == 1


@pytest.mark.parametrize(
    ("measurement", "message"),
    [
        (
            Measurement(0, 2, np.zeros(3)),
            "measurement of target 0 by robot 2: z must have 4 entries, got 3",
        ),
        (
            Measurement(1, 0, np.zeros((2, 2))),
            r"measurement of target 1 by robot 0: z must have 4 entries, got shape \(2, 2\)",
        ),
        (Measurement(0, 1, np.zeros(5)), "z must have 4 entries, got 5"),
        (Measurement(0, 1, ["a", "b", "c", "d"]), "z must be 4 numbers"),
        (Measurement(0, 1.0, np.zeros(4)), "robot index must be an int, got 1.0"),
        (Measurement(0, True, np.zeros(4)), "robot index must be an int, got True"),
        (Measurement(0.0, 1, np.zeros(4)), "target index must be an int, got 0.0"),
        (Measurement(np.bool_(False), 1, np.zeros(4)), "target index must be an int"),
        (Measurement(2, 1, np.zeros(4)), "measurement of unknown target 2"),
        (Measurement(0, -1, np.zeros(4)), "measurement by unknown robot -1"),
    ],
)
def test_malformed_measurements_raise_naming_the_field(measurement, message):
    """A wrong-length z or a float/bool index gave numpy's internals (or silently indexed
    with True); now a ValueError naming the field, and nothing is updated."""
    bank = one_target_bank()
    before = [(e.x.copy(), e.P.copy()) for e in bank.estimates]
    good = Measurement(1, 1, np.full(4, 0.1))
    with pytest.raises(ValueError, match=message):
        bank.correct(np.zeros((3, 2)), [good, measurement])
    for e, (x, P) in zip(bank.estimates, before, strict=True):
        np.testing.assert_array_equal(e.x, x)
        np.testing.assert_array_equal(e.P, P)
    assert bank.rejected_measurements == 0


def test_numpy_integer_indices_and_column_z_are_accepted():
    bank, twin = one_target_bank(), one_target_bank()
    z = np.array([0.1, -0.2, 0.3, 0.0])
    bank.step(np.zeros((3, 2)), [Measurement(np.int64(0), np.int32(2), z[:, None])])
    twin.step(np.zeros((3, 2)), [Measurement(0, 2, z)])
    np.testing.assert_array_equal(bank.estimates[0].x, twin.estimates[0].x)


def test_bad_sensor_positions_raise_naming_the_field():
    bank = one_target_bank()
    m = Measurement(0, 1, np.zeros(4))
    with pytest.raises(ValueError, match=r"sensors must have shape \(3, 2\), got \(2, 2\)"):
        bank.correct(np.zeros((2, 2)), [m])
    sensors = np.zeros((3, 2))
    sensors[1] = np.nan
    with pytest.raises(ValueError, match="sensors: position of robot 1"):
        bank.correct(sensors, [m])
    bank.correct(sensors, [Measurement(0, 0, np.zeros(4))])  # robot 1 not measuring: fine


@settings(max_examples=100, deadline=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    k=st.integers(1, 40),
    log_scale=st.floats(-5.0, 1.0),
    rows=st.sampled_from([4, 2]),
)
def test_information_form_equals_stacked_joseph_update(seed, k, log_scale, rows):
    """The O(k) information-form correction is the stacked O(k^3) Joseph update (with H = I
    as in the paper, and with a position-only H whose sums do not reach every state)."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((4, 4))
    P = (A @ A.T + 0.1 * np.eye(4)) * 10.0**log_scale
    x = rng.standard_normal(4)
    H = np.eye(4)[:rows]
    M_R = np.diag([10.0, 10.0, 1.0, 1.0])[:rows, :rows]
    scales = 10.0 ** rng.uniform(-3.0, 0.0, k)
    z = x[:rows] + rng.standard_normal((k, rows))
    x1, P1 = information_update(x, P, z, scales, H, M_R)
    R = np.kron(np.diag(scales), M_R)
    x2, P2 = joseph_update(x, P, z.ravel(), np.vstack([H] * k), R)
    np.testing.assert_allclose(x1, x2, rtol=1e-8, atol=1e-9 * np.abs(x2).max())
    np.testing.assert_allclose(P1, P2, rtol=1e-7, atol=1e-9 * np.abs(P2).max())
    np.testing.assert_array_equal(P1, P1.T)
    assert np.linalg.eigvalsh(P1).min() > 0
