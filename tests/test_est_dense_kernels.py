"""The small dense solvers of the kernels (estimators._dense_kernels) against numpy's LAPACK, on
both paths, and the state layout of the recursive identifier (estimators._rec_state): every
view a disjoint region of its array, the named ones where the offsets say."""

import numpy as np
import pytest

from estimators import _jit
from estimators import _rec_state as layout

needs_numba = pytest.mark.skipif(not _jit.numba_enabled(), reason="numba not installed or FXBENCH_NO_NUMBA set")


def _paths():
    out = [pytest.param(_jit.interpreted, id="interpreted")]
    out.append(pytest.param(_jit.kernels, id="compiled", marks=needs_numba))
    return out


def _spd(k, cond, seed):
    """A symmetric positive definite k x k matrix with condition number ``cond``."""
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.standard_normal((k, k)))
    w = np.logspace(0.0, np.log10(cond), k)
    return (Q * w) @ Q.T


@pytest.mark.parametrize("get", _paths())
@pytest.mark.parametrize("k", [1, 2, 3, 5, 8])
def test_jacobi_eigh_is_the_symmetric_eigendecomposition(get, k):
    kern = get()
    rng = np.random.default_rng(k)
    B = rng.standard_normal((k, k))
    T = B + B.T  # indefinite, distinct eigenvalues (almost surely)
    T0 = T.copy()
    w, V = kern._jacobi_eigh(T)
    np.testing.assert_array_equal(T, T0)  # input left unchanged
    np.testing.assert_allclose(w, np.linalg.eigvalsh(T), rtol=0, atol=1e-12 * np.abs(T).max())
    assert np.all(np.diff(w) >= 0.0)  # ascending, like numpy.linalg.eigh
    np.testing.assert_allclose(V.T @ V, np.eye(k), atol=1e-13)
    np.testing.assert_allclose(T @ V, V * w, atol=1e-12 * np.abs(T).max())


@pytest.mark.parametrize("get", _paths())
def test_jacobi_eigh_of_a_diagonal_matrix_is_exact(get):
    w, V = get()._jacobi_eigh(np.diag([3.0, -1.0, 2.0]))
    np.testing.assert_array_equal(w, [-1.0, 2.0, 3.0])
    np.testing.assert_array_equal(np.abs(V), np.eye(3)[:, [1, 2, 0]])


@pytest.mark.parametrize("get", _paths())
@pytest.mark.parametrize("k, cond", [(1, 1.0), (3, 1e3), (6, 1e8)])
def test_chol_solve_solves_and_reports_the_smallest_pivot(get, k, cond):
    N = _spd(k, cond, seed=k)
    R = np.random.default_rng(10 + k).standard_normal((k, 2))
    ok, X, pivot = get()._chol_solve(N, R)
    assert ok
    np.testing.assert_allclose(X, np.linalg.solve(N, R), rtol=1e-14 * cond + 1e-14, atol=0)
    # the squared Cholesky pivots are the diagonal of D in N = L D L^T (L unit lower triangular)
    Lc = np.linalg.cholesky(N)
    assert pivot == pytest.approx(np.min(np.diag(Lc) ** 2), rel=1e-13 * cond + 1e-13)


@pytest.mark.parametrize("get", _paths())
def test_chol_solve_refuses_a_singular_or_indefinite_matrix(get):
    kern = get()
    R = np.ones((2, 1))
    for N in (np.array([[1.0, 1.0], [1.0, 1.0]]), np.array([[1.0, 2.0], [2.0, 1.0]])):
        ok, X, pivot = kern._chol_solve(N, R)
        assert not ok and pivot == 0.0
        np.testing.assert_array_equal(X, R)


@pytest.mark.parametrize("window, keep_m", [(None, True), (40, False), (40, True)])
def test_state_views_partition_the_arrays(window, keep_m):
    n, m, l, i = 2, 2, 3, 5  # noqa: E741
    ia, fa = layout.new_state(n, m, l, i, window, keep_m)
    st = layout.views(fa, ia)
    d = (m + l) * i
    rows = window or 1
    shapes = {
        "buf": (2 * i, m + l),
        "wts": (d,),
        "S": (d, d),
        "M": (d, d) if keep_m else (1, 1),
        "ring": (rows, d),
        "ring_logw": (rows,),
        "Q": (l * i, min(n + 1, l * i)),
        "work": (layout.N_WORK, d),
    }
    owner = np.full(fa.size, -1)
    for k, name in enumerate(["fst", *shapes]):
        view = getattr(st, name)
        if name != "fst":
            assert view.shape == shapes[name], name
        assert np.shares_memory(view, fa), name
        start = (view.__array_interface__["data"][0] - fa.__array_interface__["data"][0]) // 8
        region = owner[start : start + view.size]
        assert np.all(region == -1), f"{name} overlaps another view"
        region[:] = k
    assert np.all(owner >= 0)  # nothing of fa outside a view
    # the structured model and the noise variances: after the named scalars, inside fst
    A = layout.model_A(st.fst, l)
    nv = layout.noise_var(st.fst, m, l)
    assert A.shape == (l, l) and nv.shape == (m + l,)
    fa[layout.F_A : layout.F_A + l * l] = np.arange(l * l)
    np.testing.assert_array_equal(A, np.arange(l * l).reshape(l, l))
    fa[layout.F_A + l * l : layout.F_A + l * l + m + l] = 7.0
    np.testing.assert_array_equal(nv, 7.0)
    assert layout.N_FST + l * l + m + l == st.fst.size
    assert st.ist is ia
