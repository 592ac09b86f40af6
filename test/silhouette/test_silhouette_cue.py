"""The silhouette cue: Fourier energy (16) between predicted views."""


import numpy as np
import pytest

from fd_active_recog.silhouette.cue import pair_energy


def test_energy_is_symmetric_and_zero_on_the_diagonal():
    m = np.random.default_rng(1).uniform(size=(4, 7, 12))
    E = pair_energy(m, 512)
    np.testing.assert_allclose(E, np.transpose(E, (1, 0, 2)), atol=1e-7)
    np.testing.assert_allclose(E[np.arange(4), np.arange(4)], 0.0, atol=1e-7)
    expected = ((m[0, 3] - m[2, 3]) ** 2).sum() / 512  # (16)
    assert E[0, 2, 3] == pytest.approx(expected, rel=1e-5)
