import numpy as np
import pytest
import scipy.signal
from hypothesis import given, settings
from hypothesis import strategies as st

from pavedesign.errors import DesignError
from pavedesign.laguerre import laguerre_network, laguerre_sequences


def test_paper_network_values():
    A_l, L0 = laguerre_network(0.5, 5)
    b = 0.75
    expected_first_col = [0.5, b, -0.5 * b, 0.25 * b, -0.125 * b]
    np.testing.assert_allclose(A_l[:, 0], expected_first_col, rtol=0, atol=1e-15)
    # Toeplitz, lower triangular, a on the diagonal
    assert np.allclose(np.triu(A_l, 1), 0.0)
    np.testing.assert_allclose(np.diag(A_l), 0.5)
    np.testing.assert_allclose(np.diag(A_l, -1), b)
    np.testing.assert_allclose(L0, np.sqrt(b) * np.array([1, -0.5, 0.25, -0.125, 0.0625]))


@settings(max_examples=40, deadline=None)
@given(a=st.floats(0.0, 0.95), N=st.integers(1, 10))
def test_orthonormal_over_infinite_horizon(a, N):
    seq = laguerre_sequences(a, N, 3000)
    np.testing.assert_allclose(seq.T @ seq, np.eye(N), rtol=0, atol=1e-10)


@settings(max_examples=30, deadline=None)
@given(a=st.floats(0.0, 0.95), N=st.integers(1, 8), k=st.integers(0, 60))
def test_difference_equation(a, N, k):
    A_l, L0 = laguerre_network(a, N)
    seq = laguerre_sequences(a, N, k + 2)
    np.testing.assert_allclose(seq[k + 1], A_l @ seq[k], rtol=1e-12, atol=1e-14)
    np.testing.assert_array_equal(seq[0], L0)


@pytest.mark.parametrize("a", [0.0, 0.2, 0.5, 0.8])
def test_sequences_equal_inverse_z_transform_of_eq26(a):
    """l_i(k) = Z^-1{Gamma_i(z)} (Eq. 26-27), from scipy's lfilter of the transfer functions."""
    N, T = 6, 80
    seq = laguerre_sequences(a, N, T)
    impulse = np.zeros(T)
    impulse[0] = 1.0
    x = scipy.signal.lfilter([np.sqrt(1 - a * a)], [1.0, -a], impulse)
    for i in range(N):
        np.testing.assert_allclose(seq[:, i], x, rtol=0, atol=1e-13)
        x = scipy.signal.lfilter([-a, 1.0], [1.0, -a], x)  # (z^-1 - a) / (1 - a z^-1)


def test_a_zero_is_a_shift_register():
    seq = laguerre_sequences(0.0, 4, 10)
    # exact: with a = 0 every entry is a product or sum of 0 and 1 (sqrt(1 - 0) = 1)
    np.testing.assert_array_equal(seq[:4], np.eye(4))
    np.testing.assert_array_equal(seq[4:], 0.0)


def test_printed_eq29_is_not_orthonormal():
    """The paper prints a^2 (not a^2 beta) in row 4 of column 1; that breaks orthonormality."""
    a, N = 0.5, 5
    A_l, L0 = laguerre_network(a, N)
    A_print = A_l.copy()
    for j in range(N - 3):
        A_print[3 + j, j] = a**2
    L = L0.copy()
    G = np.zeros((N, N))
    for _ in range(3000):
        G += np.outer(L, L)
        L = A_print @ L
    assert np.max(np.abs(G - np.eye(N))) > 0.01


@pytest.mark.parametrize(
    ("a", "N", "match"),
    [
        (1.0, 5, "0 <= a < 1"),
        (-0.1, 5, "0 <= a < 1"),
        (float("nan"), 5, "finite"),
        ("0.5", 5, "finite real"),
        (0.5, 0, ">= 1"),
        (0.5, 2.5, "integer"),
        (0.5, True, "integer"),
    ],
)
def test_bad_parameters_raise(a, N, match):
    with pytest.raises(DesignError, match=match):
        laguerre_network(a, N)


def test_bad_sample_count_raises():
    with pytest.raises(DesignError, match="n_samples"):
        laguerre_sequences(0.5, 3, 0)
