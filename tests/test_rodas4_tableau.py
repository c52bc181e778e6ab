"""The Rodas4 tableau the compiled kernel steps with (``_rodas_kernel.RODAS4``) is Rodas4:
its coefficients, in RODAS's transformed variables (Hairer & Wanner, Solving ODEs II, Sec. IV.7),
give back the method's stage times and gamma_i and satisfy its order conditions up to 4.
No kernel is compiled here."""

import numpy as np
import pytest

from armnav.integrators import _rodas_kernel as K


def _original():
    """(alpha_ij, Gamma, b) of the untransformed method: a = alpha Gamma^-1,
    c = diag(1/gamma) - Gamma^-1, and y_1 = stage 6 + k_6 (stiffly accurate)."""
    r = K.RODAS4
    a, c = np.array(r.a), np.array(r.c)
    gam = np.linalg.inv(np.eye(6) / r.gamma - c)
    alpha = a @ gam
    m = a[5].copy()
    m[5] = 1.0
    return alpha, gam, m @ gam


def test_the_tableau_gives_back_its_stage_times_and_gammas():
    alpha, gam, _ = _original()
    assert np.allclose(alpha.sum(axis=1), K.RODAS4.alpha, rtol=0, atol=1e-13)
    assert np.allclose(gam.sum(axis=1), K.RODAS4.d, rtol=0, atol=1e-13)


def test_the_tableau_has_order_four():
    """Hairer & Wanner's Table IV.7.1 conditions, beta = alpha + Gamma's strict lower part."""
    alpha, gam, b = _original()
    g = K.RODAS4.gamma
    al = alpha.sum(axis=1)
    beta = alpha + np.tril(gam, -1)
    bp = beta.sum(axis=1)
    conditions = {
        "1": (b.sum(), 1.0),
        "2": (b @ bp, 0.5 - g),
        "3a": (b @ al ** 2, 1 / 3),
        "3b": (b @ beta @ bp, 1 / 6 - g + g * g),
        "4a": (b @ al ** 3, 1 / 4),
        "4b": (b @ (al * (alpha @ bp)), 1 / 8 - g / 3),
        "4c": (b @ beta @ al ** 2, 1 / 12 - g / 3),
        "4d": (b @ beta @ beta @ bp, 1 / 24 - g / 2 + 1.5 * g * g - g ** 3),
    }
    for name, (got, want) in conditions.items():
        assert got == pytest.approx(want, abs=1e-13), name


def test_the_stage_tables_are_the_tableau():
    """The arrays the stage loop indexes are the record's rows, not a second copy."""
    assert np.array_equal(K.STAGE_A, np.array(K.RODAS4.a))
    assert np.array_equal(K.STAGE_C, np.array(K.RODAS4.c))
    assert np.array_equal(K.STAGE_ALPHA, K.RODAS4.alpha) and np.array_equal(K.STAGE_GAMMA, K.RODAS4.d)
