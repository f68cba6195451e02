"""SymmetricBatch: the per-sample S kept as lower triangles, indexed like the full (N, n, n) array."""

import numpy as np
import pytest

from flexcert import verify


@pytest.fixture
def full():
    rng = np.random.default_rng(0)
    A = rng.normal(size=(7, 4, 4))
    return A + np.swapaxes(A, 1, 2)


def test_the_batch_indexes_like_the_full_array(full):
    batch = verify.SymmetricBatch.from_full(full)
    assert batch.shape == (7, 4, 4) and len(batch) == 7 and batch.packed.shape == (7, verify.packed_size(4)) == (7, 10)
    assert batch.nbytes == 7 * 10 * 8
    np.testing.assert_array_equal(np.asarray(batch), full)
    np.testing.assert_array_equal(batch[2], full[2])
    np.testing.assert_array_equal(batch[1:5], full[1:5])
    np.testing.assert_array_equal(batch[[6, 0, 3]], full[[6, 0, 3]])
    np.testing.assert_array_equal(batch[:, 1, 3], full[:, 1, 3])
    assert batch[4, 2, 0] == full[4, 2, 0] and batch[4, 0, 2] == full[4, 0, 2]
    np.testing.assert_array_equal(batch[3, 1], full[3, 1])
    np.testing.assert_array_equal(np.stack(list(batch)), full)
    assert batch.packed[0, 4] == full[0, 2, 1]                        # (i, j) = (2, 1) at i(i+1)/2 + j = 4


def test_take_and_scaling_keep_a_batch(full):
    batch = verify.SymmetricBatch.from_full(full)
    part = batch.take([5, 1])
    assert isinstance(part, verify.SymmetricBatch)
    np.testing.assert_array_equal(np.asarray(part), full[[5, 1]])
    np.testing.assert_array_equal(np.asarray(batch.take(3)), full[3:4])
    np.testing.assert_array_equal(np.asarray(batch.take(np.arange(7) % 2 == 0)), full[::2])
    for scaled, ref in ((2 * batch, 2 * full), (batch * 0.5, 0.5 * full), (batch / 1.2, full / 1.2)):
        assert isinstance(scaled, verify.SymmetricBatch)
        np.testing.assert_allclose(np.asarray(scaled), ref, rtol=1e-15)
    by_array = batch * np.full((7, 1, 1), 2.0)                      # an array: numpy's product of the full matrices
    assert type(by_array) is np.ndarray
    np.testing.assert_array_equal(by_array, 2 * full)


def test_only_the_lower_triangle_is_read(full):
    skewed = full.copy()
    skewed[:, 0, 3] += 100.0                                        # above the diagonal: ignored
    np.testing.assert_array_equal(np.asarray(verify.SymmetricBatch.from_full(skewed)), full)
    assert verify.SymmetricBatch.from_full(full[0]).shape == (1, 4, 4)


@pytest.mark.parametrize("args, match", [((np.zeros((3, 9)), 4), r"expected packed lower triangles of shape \(N, 10\)"),
                                         ((np.zeros(10), 4), r"expected packed lower triangles")])
def test_a_wrong_packed_shape_is_refused(args, match):
    with pytest.raises(ValueError, match=match):
        verify.SymmetricBatch(*args)


def test_a_non_square_batch_is_refused():
    with pytest.raises(ValueError, match=r"expected a batch of square matrices \(N, n, n\), got shape \(2, 3, 4\)"):
        verify.SymmetricBatch.from_full(np.zeros((2, 3, 4)))
