"""Equations (2)-(11): descriptors, reduction, identification and pose by FFT."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from fd_active_recog.silhouette.contour import resample_closed
from fd_active_recog.silhouette.descriptors import (
    fourier_descriptors,
    kept_indices,
    modulus_features,
    reconstruction_error,
    select_K,
)
from fd_active_recog.silhouette.match import discriminate, identify, pose_search, shift_contour

N = 256


def random_contour(seed: int, n: int = N) -> np.ndarray:
    """A smooth random star-shaped closed curve."""
    r = np.random.default_rng(seed)
    t = np.linspace(0, 2 * np.pi, 2000, endpoint=False)
    radius = 1.0 + sum(r.uniform(-0.25, 0.25) / k * np.cos(k * t + r.uniform(0, 6.3)) for k in range(2, 9))
    pts = np.column_stack([radius * np.cos(t), radius * np.sin(t)])
    return resample_closed(pts, n)


def centred_spectrum(points: np.ndarray) -> np.ndarray:
    Z = fourier_descriptors(points)
    Z[0] = 0
    return Z


@settings(max_examples=60, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    lam=st.floats(0.2, 5.0),
    phi=st.floats(-np.pi, np.pi),
    cx=st.floats(-100, 100),
    cy=st.floats(-100, 100),
    delta=st.integers(0, N - 1),
)
def test_similarity_and_start_shift_recovered(seed, lam, phi, cx, cy, delta):
    s = random_contour(seed)
    s = s - s.mean(axis=0)
    q_true = lam * np.exp(1j * phi)
    z = q_true * (s[:, 0] + 1j * s[:, 1])
    z = np.roll(z, delta) + (cx + 1j * cy)  # z(n) = q s(n - delta) + c   (4)
    Z = fourier_descriptors(np.column_stack([z.real, z.imag]))
    S = centred_spectrum(s)
    idx = kept_indices(N, N // 2 - 1)
    d, q, f = pose_search(Z[idx], S[idx][None], idx, N)
    assert abs(q[0] - q_true) < 1e-6 * lam
    assert abs((d[0] - delta + N / 2) % N - N / 2) < 1e-6
    assert f[0] < 1e-10
    assert abs(Z[0] / N - (cx + 1j * cy)) < 1e-6


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), lam=st.floats(0.5, 2.0), phi=st.floats(-3, 3), delta=st.floats(0, N))
def test_fractional_start_shift_recovered(seed, lam, phi, delta):
    s = random_contour(seed)
    z = lam * np.exp(1j * phi) * shift_contour(s, delta) @ np.array([1, 1j])
    Z = fourier_descriptors(np.column_stack([z.real, z.imag]))
    idx = kept_indices(N, 24)
    d, q, f = pose_search(Z[idx], centred_spectrum(s)[idx][None], idx, N)
    assert abs(abs(q[0]) / lam - 1) < 1e-3
    assert abs(np.angle(q[0] / np.exp(1j * phi))) < np.radians(0.1)
    assert abs((d[0] - delta + N / 2) % N - N / 2) < 0.05


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 1000), lam=st.floats(0.1, 10), phi=st.floats(-3, 3), delta=st.integers(0, N - 1))
def test_moduli_invariant_to_rotation_and_start_point(seed, lam, phi, delta):
    s = random_contour(seed)
    z = np.roll(lam * np.exp(1j * phi) * (s @ np.array([1, 1j])), delta)
    Z = fourier_descriptors(np.column_stack([z.real, z.imag]))
    S = fourier_descriptors(s)
    np.testing.assert_allclose(np.abs(Z[1:]), lam * np.abs(S[1:]), rtol=1e-9, atol=1e-9)  # (6)
    idx = kept_indices(N, 10)
    f_z = modulus_features(np.abs(Z[idx]))
    f_s = modulus_features(np.abs(S[idx]))
    np.testing.assert_allclose(f_z, f_s, atol=1e-12)


def test_identification_matches_brute_force_minimum():
    rng = np.random.default_rng(0)
    a = rng.uniform(0.1, 2, 40)
    rows = rng.uniform(0.1, 2, (5, 40))
    unit = rows / np.linalg.norm(rows, axis=1, keepdims=True)
    J, lam_norm = identify(a, unit)
    for r, j, ln in zip(rows, J, lam_norm, strict=False):
        lams = np.linspace(0, 5, 200_001)
        brute = ((a[None] - lams[:, None] * r[None]) ** 2).sum(axis=1)  # (7)
        lam_star = a @ r / (r @ r)
        assert abs(brute.min() / (a @ a) - j) < 1e-6  # (8) normalised
        assert abs(lam_star * np.linalg.norm(r) - ln) < 1e-9
    assert identify(a, (a / np.linalg.norm(a))[None])[0][0] < 1e-12


def test_fine_score_equals_direct_cost_at_best_shift():
    s, t = random_contour(1), random_contour(2)
    Zh, S = centred_spectrum(t), centred_spectrum(s)
    idx = kept_indices(N, 40)
    d, q, f = pose_search(Zh[idx], S[idx][None], idx, N)
    k_signed = np.where(idx > N // 2, idx - N, idx)
    P = S[idx] * np.exp(-2j * np.pi * k_signed * d[0] / N)
    direct = np.sum(np.abs(Zh[idx] - q[0] * P) ** 2) / np.sum(np.abs(Zh[idx]) ** 2)  # (9)
    assert abs(direct - f[0]) < 1e-9
    for shift in range(0, N, 17):  # no integer shift does better than the refined one
        P = S[idx] * np.exp(-2j * np.pi * k_signed * shift / N)
        qq = np.vdot(P, Zh[idx]) / np.vdot(P, P)
        assert np.sum(np.abs(Zh[idx] - qq * P) ** 2) / np.sum(np.abs(Zh[idx]) ** 2) >= f[0] - 1e-9


def test_select_K_meets_chi_and_is_minimal():
    S = np.stack([centred_spectrum(random_contour(i) * 100) for i in range(6)])
    for chi in (0.05, 0.5, 2.0):
        K = select_K(S, chi)
        err = reconstruction_error(S, K)
        assert (err < chi).all()
        assert (reconstruction_error(S, np.maximum(K - 1, 0)) >= chi).all()
    assert (select_K(S, 0.05) >= select_K(S, 0.5)).all()


def test_kept_indices_are_both_ends():
    np.testing.assert_array_equal(kept_indices(16, 3), [1, 2, 3, 13, 14, 15])


def test_discrimination_criteria():
    prototypes = np.array([[0.0, 0, 0], [1.0, 0, 0], [5.0, 0, 0]])
    radii = np.array([0.5, 0.1, 0.1])
    z = np.array([0.3, 0, 0])
    np.testing.assert_array_equal(discriminate(z, prototypes, radii, 1e-3), [0])  # criterion 1
    z = np.array([3.2, 0, 0])  # outside every cluster: criterion 2 keeps the nearest ones
    np.testing.assert_array_equal(discriminate(z, prototypes, radii, 1e-3), [2])
    np.testing.assert_array_equal(discriminate(z, prototypes, radii, 0.5), [1, 2])
    # epsilon 0 still keeps the nearest cluster: a search over nothing would have no answer.
    np.testing.assert_array_equal(discriminate(z, prototypes, radii, 0.0), [2])


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 1000), lam=st.floats(0.5, 2.0), phi=st.floats(-3, 3), delta=st.integers(0, N - 1))
def test_constrained_fit_recovers_shift_at_the_true_angle_and_rejects_a_wrong_one(seed, lam, phi, delta):
    from fd_active_recog.silhouette.match import constrained_fit

    s = random_contour(seed)
    s = s - s.mean(axis=0)
    z = np.roll(lam * np.exp(1j * phi) * (s @ np.array([1, 1j])), delta)
    Z = fourier_descriptors(np.column_stack([z.real, z.imag]))
    idx = kept_indices(N, 24)
    S = centred_spectrum(s)[idx][None]
    d, lam_hat, f = constrained_fit(Z[idx], S, np.array([phi]), idx, N)
    assert f[0] < 1e-9 and abs(lam_hat[0] - lam) < 1e-6 * lam
    _, _, f_free = pose_search(Z[idx], S, idx, N)
    _, _, f_wrong = constrained_fit(Z[idx], S, np.array([phi + 2.0]), idx, N)
    assert f_wrong[0] >= f_free[0] - 1e-12
