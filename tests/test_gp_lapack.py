"""The GIL-free LAPACK wrappers against scipy.linalg.lapack, the BLAS thread count they run
under, and the first fit's two starts side by side against one after the other."""

import threading

import numpy as np
import pytest
from scipy.linalg import lapack as scipy_lapack

from bipednav_cli.gp import lapack
from bipednav_cli.gp.config import GPConfig
from bipednav_cli.gp.regressor import TerrainGP


def _spd(n: int, seed: int) -> np.ndarray:
    A = np.random.default_rng(seed).normal(size=(n, n))
    return A @ A.T + n * np.eye(n)


def _bits(a: np.ndarray) -> bytes:
    return np.ascontiguousarray(a).tobytes()


@pytest.mark.parametrize("n", [1, 2, 9, 130, 1030])
def test_wrappers_give_scipys_results_bit_for_bit(n):
    K = _spd(n, n)
    ref, ref_info = scipy_lapack.dpotrf(K.T, lower=0, clean=1, overwrite_a=0)
    U = np.array(K.T, order="F")
    assert lapack.potrf_upper(U) == ref_info == 0
    assert _bits(U) == _bits(ref)
    assert np.all(np.tril(U, -1) == 0.0)
    b = np.random.default_rng(1).normal(size=n)
    b_before = b.copy()
    assert _bits(lapack.potrs_upper(U, b)) == _bits(scipy_lapack.dpotrs(ref, b, lower=0)[0])
    assert _bits(b) == _bits(b_before)
    ref_inv, _ = scipy_lapack.dpotri(np.array(ref, order="F"), lower=0, overwrite_c=1)
    assert lapack.potri_upper(U) == 0
    assert _bits(U) == _bits(ref_inv)


def test_a_matrix_that_is_not_positive_definite_reports_the_failing_minor():
    K = _spd(12, 3)
    K[6, 6] = -1.0
    _, ref_info = scipy_lapack.dpotrf(K.T, lower=0, clean=1, overwrite_a=0)
    U = np.array(K.T, order="F")
    assert lapack.potrf_upper(U) == ref_info == 7


def test_wrappers_refuse_what_lapack_cannot_take():
    K = _spd(4, 0)
    with pytest.raises(ValueError, match="Fortran order"):
        lapack.potrf_upper(np.array(K[:, :3], order="F"))
    with pytest.raises(ValueError, match="Fortran order"):
        lapack.potrf_upper(K.astype(np.float32, order="F"))
    with pytest.raises(ValueError, match="Fortran order"):
        lapack.potrf_upper(np.ones((3, 3), order="C") + np.eye(3)[:, ::-1])
    frozen = np.array(K, order="F")
    frozen.flags.writeable = False
    with pytest.raises(ValueError, match="writable"):
        lapack.potrf_upper(frozen)
    with pytest.raises(ValueError, match="right-hand side"):
        lapack.potrs_upper(np.array(K, order="F"), np.ones(5))


@pytest.fixture
def two_blas_threads():
    blas = lapack._openblas()
    if not blas.usable:
        pytest.skip("no OpenBLAS whose thread count can be set")
    saved = blas.counts()
    blas.set_counts((2,) * len(saved))
    yield blas
    blas.set_counts(saved)


def test_small_calls_run_on_one_thread_large_ones_on_the_set_count(two_blas_threads):
    blas = two_blas_threads
    with lapack.blas_threads.for_size(lapack.SINGLE_THREAD_BELOW - 1):
        assert set(blas.counts()) == {1}
    assert set(blas.counts()) == {2}
    with lapack.blas_threads.for_size(lapack.SINGLE_THREAD_BELOW):
        assert set(blas.counts()) == {2}


def test_overlapping_small_calls_keep_one_thread_until_the_last_ends(two_blas_threads):
    """Thread A starts a small call, thread B starts one and A ends first: B still runs on one
    thread, and a large call waits until B has ended."""
    blas = two_blas_threads
    a_in, a_may_end, b_in, b_may_end = (threading.Event() for _ in range(4))
    seen = {}

    def small(name, entered, may_end):
        with lapack.blas_threads.for_size(100):
            entered.set()
            may_end.wait(10)
            seen[name] = blas.counts()

    def large():
        with lapack.blas_threads.for_size(2000):
            seen["large"] = (blas.counts(), b_in.is_set() and "b" in seen)

    a = threading.Thread(target=small, args=("a", a_in, a_may_end))
    b = threading.Thread(target=small, args=("b", b_in, b_may_end))
    big = threading.Thread(target=large)
    a.start()
    a_in.wait(10)
    b.start()
    b_in.wait(10)
    a_may_end.set()
    a.join(10)
    big.start()
    b_may_end.set()
    b.join(10)
    big.join(10)
    assert set(seen["a"]) == {1} and set(seen["b"]) == {1}
    assert set(seen["large"][0]) == {2} and seen["large"][1]
    assert set(blas.counts()) == {2}


def test_calls_do_not_nest():
    with lapack.blas_threads.for_size(100):
        with pytest.raises(RuntimeError, match="nest"):
            with lapack.blas_threads.for_size(2000):
                pass
    with lapack.blas_threads.for_size(100):  # and the first call's state is intact
        pass


def test_without_a_usable_openblas_small_calls_still_run_on_one_thread(monkeypatch):
    from threadpoolctl import threadpool_info, threadpool_limits

    class Unusable:
        usable = False

    monkeypatch.setattr(lapack, "_openblas", lambda: Unusable())
    assert not lapack.blas_threads.can_overlap
    with threadpool_limits(limits=2, user_api="blas"):
        with lapack.blas_threads.for_size(100):
            assert {lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"} == {1}


def _first_fit(kernel: str, monkeypatch, overlap: bool, n_points: int = 150) -> tuple[bytes, list[float]]:
    monkeypatch.setattr(type(lapack.blas_threads), "can_overlap",
                        property(lambda self: overlap and lapack._openblas().usable))
    rng = np.random.default_rng(11)
    X = rng.uniform(-5.0, 5.0, (n_points, 2))
    gp = TerrainGP(GPConfig(kernel=kernel, iterations_initial=15), (-5.0, 5.0, -5.0, 5.0), 2)
    gp.fit(X, np.sin(X[:, 0]) * np.cos(0.7 * X[:, 1]) + 0.01 * rng.normal(size=n_points))
    mean = np.asarray(gp.predict(X[:20]).mean)
    return mean.tobytes(), list(gp.losses)


@pytest.mark.parametrize("kernel", ["rbf", "ak"])
def test_the_two_starts_side_by_side_give_the_one_thread_numbers(kernel, monkeypatch, two_blas_threads):
    """The two starts in threads, with OpenBLAS set to two threads, give what one start after
    the other gives with OpenBLAS on one thread: the small factorisations' count is ours."""
    blas = two_blas_threads
    if not blas.usable:
        pytest.skip("OpenBLAS's count is not ours to set here: the starts run one after the other")
    blas.set_counts((1,) * len(blas.counts()))
    one_thread = _first_fit(kernel, monkeypatch, overlap=False)
    blas.set_counts((2,) * len(blas.counts()))
    for _ in range(3):
        assert _first_fit(kernel, monkeypatch, overlap=True) == one_thread
        assert set(blas.counts()) == {2}


def test_large_fits_side_by_side_give_what_they_give_one_after_the_other(monkeypatch, two_blas_threads):
    """Above SINGLE_THREAD_BELOW points each factorisation runs alone on the process's count."""
    if not two_blas_threads.usable:
        pytest.skip("OpenBLAS's count is not ours to set here")
    n = lapack.SINGLE_THREAD_BELOW + 60
    sequential = _first_fit("rbf", monkeypatch, overlap=False, n_points=n)
    assert _first_fit("rbf", monkeypatch, overlap=True, n_points=n) == sequential
