"""Matching a scene contour against database views: discrimination, identification, pose (A.2)."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np


def discriminate(
    z: np.ndarray, prototypes: np.ndarray, radii: np.ndarray, epsilon: float
) -> np.ndarray:
    """Clusters kept for a scene point `z` in the 3-modulus space (A.2 step 4).

    Criterion 1: D(p_k, z) < R_k. Criterion 2: |D(p_k, z) - D_min| <= epsilon, so that the
    nearest cluster is always kept (with epsilon 0 too).
    """
    D = np.linalg.norm(prototypes - z, axis=1)
    return np.nonzero((D < radii) | (D - D.min() <= epsilon))[0]


def identify(
    scene_moduli: np.ndarray, unit_moduli: np.ndarray | list[np.ndarray]
) -> tuple[np.ndarray, np.ndarray]:
    """Normalised J_r (eq. 8 over |Zh|^T |Zh|) and lambda_r (eq. 7) for all rows at once.

    `unit_moduli` rows are |S_r| / ||S_r||, one array or a list of row blocks (slices of the
    database, taken in order). Returns (J, lambda * ||S_r||); J is in [0, 1].
    """
    norm = float(np.linalg.norm(scene_moduli))
    blocks = unit_moduli if isinstance(unit_moduli, list) else [unit_moduli]
    unit = (scene_moduli / norm).astype(blocks[0].dtype)
    cos = np.concatenate([b @ unit for b in blocks])
    J = 1.0 - np.clip(cos.astype(np.float64), 0.0, 1.0) ** 2
    return J, cos * norm


@dataclass(frozen=True)
class _Layout:
    """Constants of a kept-coefficient layout (one per database): slices and signed frequencies."""

    k_index: np.ndarray
    n: int
    K: int
    contiguous: bool  # k = 1..K then N-K..N-1, the layout of every database
    k_abs: np.ndarray
    negative: np.ndarray  # (1, 2K) mask of negative frequencies
    k_max: int


@lru_cache(maxsize=16)
def _layout_of(k_bytes: bytes, n: int) -> _Layout:
    k_index = np.frombuffer(k_bytes, dtype=np.int64)
    K = len(k_index) // 2
    expected = np.concatenate([np.arange(1, K + 1), np.arange(n - K, n)])
    # Fractional shifts need signed frequencies: N-k is frequency -k, not N-k.
    k_signed = np.where(k_index > n // 2, k_index - n, k_index)
    k_abs = np.abs(k_signed)
    return _Layout(k_index, n, K, len(k_index) == 2 * K and np.array_equal(k_index, expected), k_abs,
                   (k_signed < 0)[None, :], int(k_abs.max()))


def _layout(k_index: np.ndarray, n: int) -> _Layout:
    return _layout_of(np.asarray(k_index, dtype=np.int64).tobytes(), n)


def _correlation(Zh: np.ndarray, S: np.ndarray, layout: _Layout) -> tuple[np.ndarray, np.ndarray]:
    """B = conj(S_r) Zh on the kept frequencies, and P_r(delta)^* Zh for every integer shift.

    With the contiguous layout B is returned as the spectrum A (m, N) it was written into, zero
    off the kept frequencies; `_correlation_at` reads it there.
    """
    n = layout.n
    # Double precision: the parabola through the peak needs it to place an exact shift to 1e-6.
    A = np.zeros((len(S), n), dtype=np.complex128)
    if layout.contiguous:
        # Written in place as two slices: numpy's fancy-index assignment into 2-D is an order of
        # magnitude slower, and a separate B would be one more (m, 2K) product and copy.
        K = layout.K
        np.multiply(np.conj(S[:, :K]), Zh[:K], out=A[:, 1 : K + 1])
        np.multiply(np.conj(S[:, K:]), Zh[K:], out=A[:, n - K :])
        return A, np.fft.ifft(A, axis=1)
    B = np.conj(S) * Zh
    A[:, layout.k_index] = B
    return B, np.fft.ifft(A, axis=1)


def _power(values: np.ndarray) -> np.ndarray:
    """|values|^2 without the square root of np.abs."""
    return values.real**2 + values.imag**2


_NEIGHBOURHOOD = np.array([-1, 0, 1])


def _peak(values: np.ndarray) -> np.ndarray:
    """Fractional argmax per row: a parabola through the best sample and its circular neighbours."""
    m, n = values.shape
    best = np.argmax(values, axis=1)
    flat = (best[:, None] + _NEIGHBOURHOOD) % n + (n * np.arange(m))[:, None]
    p0, p1, p2 = values.ravel()[flat].T
    # At a maximum the curvature is <= 0; a flat top (0) gets no fractional part.
    curvature = p0 - 2 * p1 + p2
    frac = 0.5 * (p0 - p2) / np.where(curvature < 0, curvature, -np.inf)
    return best + np.clip(frac, -0.5, 0.5)


def _correlation_at(B: np.ndarray, layout: _Layout, delta: np.ndarray) -> np.ndarray:
    """P_r(delta)^* Zh at fractional shifts, summed directly from B = conj(S_r) Zh (as `_correlation`
    returned it)."""
    # w^k by repeated multiplication: a running product is several times cheaper than exp per
    # term, and |w| = 1 makes w^-k the conjugate of w^k.
    w = np.exp(2j * np.pi * np.asarray(delta, dtype=np.float64) / layout.n)
    powers = np.empty((len(w), layout.k_max + 1), dtype=np.complex128)
    powers[:, 0] = 1.0
    powers[:, 1:] = w[:, None]
    np.cumprod(powers, axis=1, out=powers)
    if layout.contiguous:
        # Frequencies 1..K, then -K..-1: slices of the powers, no gathered copy.
        K, n = layout.K, layout.n
        positive = np.einsum("ij,ij->i", B[:, 1 : K + 1], powers[:, 1 : K + 1])
        negative = np.einsum("ij,ij->i", B[:, n - K :], np.conj(powers[:, K:0:-1]))
        return positive + negative
    terms = powers[:, layout.k_abs]
    np.conjugate(terms, out=terms, where=layout.negative)
    return np.einsum("ij,ij->i", B, terms)


def pose_search(
    Zh: np.ndarray, S: np.ndarray, k_index: np.ndarray, n: int, energy_S: np.ndarray | None = None,
    energy_Z: float | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Start-point shift delta, similarity q = lambda e^{j phi} and normalised f_r (eq. 9-11).

    P_r(delta)^* Zh for every shift is one inverse FFT of conj(S_r) Zh per candidate; the best
    integer shift is refined to a fraction of a sample by a parabola through |P^* Zh|^2, and
    q, f are evaluated there exactly. `S` is (m, 2K); `energy_S` (its rows' S^* S) and
    `energy_Z` (Zh^* Zh) may be passed when known. Returns arrays of shape (m,).
    """
    S = np.atleast_2d(S)
    Zh = np.asarray(Zh, dtype=np.complex128)  # the products are taken in double precision
    if energy_S is None:
        energy_S = np.sum(_power(S.astype(np.complex128)), axis=1)
    if energy_Z is None:
        energy_Z = float(np.sum(_power(Zh)))
    layout = _layout(k_index, n)
    B, corr = _correlation(Zh, S, layout)
    delta = _peak(_power(corr))
    c = _correlation_at(B, layout, delta)
    q = c / energy_S
    f = np.clip(1.0 - np.abs(c) ** 2 / (energy_S * energy_Z), 0.0, None)
    return delta, q, f


def constrained_fit(
    Zh: np.ndarray, S: np.ndarray, phi: np.ndarray, k_index: np.ndarray, n: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cost (9) with the in-plane rotation fixed at `phi` per row: only delta and lambda are free.

    This is how a hypothesis' prediction is checked against a new view: its pose fixes phi,
    the start point is unknown. Maximises Re(e^{-j phi} P(delta)^* Zh); returns (delta, lambda, f).
    """
    S = np.atleast_2d(S).astype(np.complex128)
    energy_S = np.sum(_power(S), axis=1)
    energy_Z = float(np.sum(_power(Zh)))
    layout = _layout(k_index, n)
    B, corr = _correlation(Zh, S, layout)
    turn = np.exp(-1j * np.asarray(phi))[:, None]
    delta = _peak((turn * corr).real)
    c = (turn[:, 0] * _correlation_at(B, layout, delta)).real
    c = np.maximum(c, 0.0)
    return delta, c / energy_S, np.clip(1.0 - c**2 / (energy_S * energy_Z), 0.0, None)


def shift_contour(points: np.ndarray, delta: float) -> np.ndarray:
    """Contour with its start point moved by `delta` samples (fractional shifts via the spectrum)."""
    n = len(points)
    z = points[:, 0] + 1j * points[:, 1]
    k = np.fft.fftfreq(n, 1.0 / n)
    shifted = np.fft.ifft(np.fft.fft(z) * np.exp(-2j * np.pi * k * delta / n))
    return np.column_stack([shifted.real, shifted.imag])
