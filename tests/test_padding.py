"""The static-shape helpers: sizes and chunks."""

from hypothesis import given
from hypothesis import strategies as st

from continuumkit.padding import bucket_size, fine_bucket_size, padded_chunks


@given(st.integers(1, 10**6))
def test_bucket_sizes_cover_n_with_bounded_padding(n):
    b = bucket_size(n, minimum=1)
    assert b >= n and b & (b - 1) == 0 and b < 2 * n
    f = fine_bucket_size(n, 1024)
    assert f >= n and f >= 1024 and f % 256 == 0
    assert n <= 1024 or f <= 1.25 * n + 1  # at most 25 % padding beyond the first quantum


def test_fine_bucket_sizes_are_few():
    sizes = {fine_bucket_size(n, 1024) for n in range(1, 200_000, 7)}
    assert len(sizes) <= 4 * 8 + 1  # four per octave over 1024 .. 200k


@given(st.integers(0, 500), st.integers(1, 64))
def test_padded_chunks_cover_every_row_once(n, size):
    seen = []
    for rows, idx in padded_chunks(n, size):
        assert idx.shape == (size,) and 1 <= rows <= size
        assert (idx[rows:] == idx[0]).all()
        seen.extend(idx[:rows].tolist())
    assert seen == list(range(n))
