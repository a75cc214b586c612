"""The Fourier backend: statistics and evaluation of sin and cos mappings.

With ``a_j(z) = w_j·z + b_j`` the product-to-sum identities turn every
statistic of a sin or cos mapping into sums of complex exponentials over the
points. With point weights ``c_k`` (sample weights, or sample weights times a
target) and ``F(ω) = Σ_k c_k exp(i ω·z_k)``::

    Σ c sin a_i sin a_j = ½ Re[e^{i(b_i-b_j)} F(w_i-w_j) - e^{i(b_i+b_j)} F(w_i+w_j)]
    Σ c cos a_i cos a_j = ½ Re[e^{i(b_i-b_j)} F(w_i-w_j) + e^{i(b_i+b_j)} F(w_i+w_j)]
    Σ c sin a_j = Im[e^{i b_j} F(w_j)],   Σ c cos a_j = Re[e^{i b_j} F(w_j)]

F at the M² frequencies ``w_i ± w_j`` (i <= j) is one type-3 non-uniform FFT
from the n points: about n + M² work plus an FFT over the space-bandwidth grid
(the points' extent times the frequencies' extent), instead of the n M² of the
direct backend. The same transform with the roles of points and frequencies
swapped evaluates a fitted model at n points in about n + M work.

finufft is an optional dependency, imported where it is needed. Its accuracy
``eps`` is relative to the sum of the strengths' magnitudes: a Gram entry is off
by a fraction of ``eps · Σ w``, the size of the Gram's diagonal.
"""

import functools
import math

import numpy as np

from rmr_sklearn._stats import (
    SufficientStats,
    available_memory,
    check_gram_fits_memory,
)

__all__ = [
    "DEFAULT_EPS",
    "check_applies",
    "check_grid_fits",
    "fourier_applies",
    "fourier_seconds",
    "fourier_stats",
    "grid_bytes",
    "grid_points",
    "halfwidth",
    "import_finufft",
    "phases_of",
    "plan_transform",
    "point_halfwidth",
    "real_part",
    "standardised_columns",
    "stats_seconds",
]

# finufft's accuracy, relative to the strengths' sum: at 1e-14 the statistics
# differ from the direct backend's by about as much as the direct backend's own
# summation orders do (n_jobs, batch_size), and so do ridge models solved from
# them even at alpha=1e-6; 1e-12 is 50 times further off, for 10-20% less time.
DEFAULT_EPS = 1e-14

_MISSING_FINUFFT = 'The nufft backend needs finufft: pip install "rmr_sklearn[fast]"'

# Frequencies of one plan: M <= 2048 takes a single plan (a plan's setup and
# spreading pass over all n points, so fewer is faster), and a plan holds about
# 130 bytes per frequency (its frequencies, finufft's copies, sort and
# deconvolution factors, phases, one output row), about 0.5 GiB here.
_MAX_FREQUENCIES = 2**22
# Complex strengths (or outputs) of one execute: n_trans is split into batches
# when groups times targets times points exceed this.
_STRENGTH_BYTES = 256 * 2**20
# Points of one chunk of the statistics' rows. The statistics are sums over
# the rows, taken a chunk at a time so that a fit's memory does not grow with
# n: a chunk holds about 80 bytes a point in 2-d (our standardised columns and
# finufft's rescaled copy, its phases and sort index, a strength vector and
# finufft's phased copy). finufft's type-3 setpts takes the points and the
# frequencies together, so every chunk repeats the frequencies' setup, and
# its execute their interpolation and FFT: measured at M=850 (723,350
# frequencies, one thread), 1.4 s a chunk against 2.2 µs a point. A chunk is
# at least 2^20 points and twice a plan's frequencies: its memory stays of
# the order of the plan's own (about 130 bytes a frequency) and the repeat
# costs less than half its points' work. M=850: chunks of up to 1,446,700
# points, about 115 MB; a 2M-point fit takes two and peaks at about 410 MB
# (490 MB in one).
_CHUNK_POINTS = 2**20
_CHUNK_POINTS_PER_FREQUENCY = 2
# finufft chooses its upsampling factor by a speed heuristic that, with several
# threads in 1-d and 2-d, picks 1.25: at eps=1e-12 that needs a wider kernel
# than finufft has, and two digits are silently lost. 2.0 reaches any eps and
# makes the grid's size predictable.
_UPSAMPLING = 2.0

# By number of features (the kernel's work grows as its width to that power):
# "plan": per plan; "plan_point": per point and plan (sorting, rescaling,
# phases); "plan_frequency": per frequency and plan (finufft's deconvolution
# factors, our frequencies and phases); "spread": per point and transform;
# "interpolate": per frequency and transform (with our assembly of each
# group's entries); "fft": per G log2 G and transform, G the grid's points.
# Seconds per unit on one thread, fitted by ``benchmarks/calibrate_fourier.py
# calibrate --repeats 2`` (finufft 2.6.0, the 2-core development machine,
# 2026-12-18). Those of the calibration before put nufft's statistics at
# 2.1-2.3 times their time (2-d, M = 500-2000: 0.65 s modeled for 0.31 s at
# M = 1000), so auto summed 30,000 rows of 2-d data directly at M = 1000 and
# 2000, 2.5 and 2 times slower than by nufft.
_FOURIER_COST = {
    1: {
        "plan": 6.12e-4,
        "plan_point": 2.22e-8,
        "plan_frequency": 6.26e-8,
        "spread": 4.95e-8,
        "interpolate": 5.57e-8,
        "fft": 1.72e-9,
    },
    2: {
        "plan": 1.69e-3,
        "plan_point": 1.37e-8,
        "plan_frequency": 1.12e-7,
        "spread": 2.16e-7,
        "interpolate": 2.08e-7,
        "fft": 4.58e-10,
    },
    3: {
        "plan": 0.0,
        "plan_point": 5.58e-8,
        "plan_frequency": 2.49e-7,
        "spread": 1.35e-6,
        "interpolate": 1.19e-6,
        "fft": 4.02e-10,
    },
}
# Share of a second thread's speed that finufft gains (its spreading and
# interpolation scale less well than the direct backend's independent blocks):
# 0.44-0.54 in the same runs (2-d, 100,000 rows at M = 1000 and 1,000,000 at
# 500; on 30,000 rows at M = 250, 0.04 s, two threads were slower).
_FOURIER_THREAD_GAIN = 0.5


def import_finufft():
    try:
        import finufft
    except ImportError as error:
        raise ImportError(_MISSING_FINUFFT) from error
    return finufft


def fourier_applies(feature_map):
    """Whether the Fourier backend can compute this mapping's statistics.

    Parameters
    ----------
    feature_map : FeatureMap

    Returns
    -------
    applies : bool
        True for the ``"sin"`` and ``"cos"`` activations (given by name, not
        as callables) of 1 to 3 input features.
    """
    activation = feature_map.activation
    return (
        isinstance(activation, str)
        and activation in ("sin", "cos")
        and 1 <= feature_map.n_features <= 3
    )


def check_applies(feature_map):
    if not fourier_applies(feature_map):
        raise ValueError(
            "The nufft backend needs the 'sin' or 'cos' activation and 1 to 3 "
            f"features; got activation={feature_map.activation!r} and "
            f"{feature_map.n_features} features."
        )


def standardised_columns(feature_map, X):
    """The columns of ``(X - mean) / scale`` in float64, each contiguous (the
    layout finufft takes), one column at a time (no temporary of all of X)."""
    if feature_map.mean is None:
        return [np.ascontiguousarray(column, dtype=np.float64) for column in X.T]
    columns = []
    for column, mean, scale in zip(
        X.T, feature_map.mean, feature_map.scale, strict=True
    ):
        column = np.subtract(column, mean, dtype=np.float64)
        column /= scale
        columns.append(column)
    return columns


def phases_of(feature_map):
    """``e^{i b_j}``."""
    return np.exp(1j * feature_map.bias)


def real_part(F, activation):
    """``Im F`` for sin, ``Re F`` for cos, when F carries the phases ``e^{i b}``."""
    return F.imag if activation == "sin" else F.real


# -- the transform's grid -----------------------------------------------------


def halfwidth(low, high):
    """finufft's half-width of intervals: about their centre, or about 0 when
    that widens them by less than 10% (finufft then does not re-centre)."""
    low, high = np.asarray(low, dtype=np.float64), np.asarray(high, dtype=np.float64)
    halfwidth, centre = (high - low) / 2, np.abs(high + low) / 2
    return np.where(centre < 0.1 * halfwidth, halfwidth + centre, halfwidth)


def point_halfwidth(feature_map, X):
    """Half-width per dimension of the standardised points, as finufft sees
    them: with the frequencies' extent, it sets the size of finufft's grid.

    Parameters
    ----------
    feature_map : FeatureMap
    X : ndarray of shape (n_samples, n_features)
        Raw rows (at least one).

    Returns
    -------
    halfwidth : ndarray of shape (n_features,)
    """
    low = np.min(X, axis=0).astype(np.float64)
    high = np.max(X, axis=0).astype(np.float64)
    if feature_map.mean is not None:
        low = (low - feature_map.mean) / feature_map.scale
        high = (high - feature_map.mean) / feature_map.scale
    return halfwidth(low, high)


def _gram_halfwidth(weights):
    """Half-width per dimension of the frequencies ``w_i ± w_j`` and ``w_j``
    (at most ``2 max |w|``), once turned into the half-space of
    :func:`_to_half_space`: half of that in the first dimension."""
    halfwidth = 2 * np.abs(weights).max(axis=0)
    halfwidth[0] /= 2
    return halfwidth


def _to_half_space(frequencies):
    """Turn the frequencies (columns, in place) with a negative first
    coordinate around: ``F(-ω) = conj F(ω)`` for real strengths, and the
    frequencies' half-width, hence the FFT grid, halves in that dimension.
    Returns which were turned, for :func:`_from_half_space`."""
    turned = frequencies[0] < 0
    for column in frequencies:
        np.negative(column, out=column, where=turned)
    return turned


def _from_half_space(F, turned):
    """F at the original frequencies, in place, from F at the turned ones."""
    np.conjugate(F, out=F, where=turned)
    return F


def _kernel_width(eps):
    """Grid points per dimension of finufft 2.5's kernel at upsampling 2 (its
    rule for a type-3 transform, at the widest of its dimensions)."""
    return min(16, math.ceil(math.log(0.5 / eps) / (math.pi * math.sqrt(0.5)) + 1))


def _fft_size(n):
    """The smallest even 2^a 3^b 5^c >= n, as finufft sizes its grids."""
    size = n + n % 2
    while True:
        rest = size
        for factor in (2, 3, 5):
            while rest % factor == 0:
                rest //= factor
        if rest == 1:
            return size
        size += 2


def grid_points(point_halfwidth, frequency_halfwidth, eps=DEFAULT_EPS):
    """Points of the FFT grid of a type-3 transform, by finufft's rule.

    Parameters
    ----------
    point_halfwidth, frequency_halfwidth : array-like of shape (n_features,)
        Half-widths, per dimension, of the points and of the frequencies.
    eps : float, default=1e-14
        Requested accuracy.

    Returns
    -------
    n_points : float
        The product over dimensions of the inner (FFT) grid's sizes; a float,
        since raw coordinates can make it larger than any integer type.
    """
    width = _kernel_width(eps)
    total = 1.0
    for X, S in zip(
        np.atleast_1d(point_halfwidth), np.atleast_1d(frequency_halfwidth), strict=True
    ):
        # finufft keeps X S >= 1 for points or frequencies of no extent.
        outer = 2 * _UPSAMPLING * max(float(X) * float(S), 1.0) / math.pi + width + 1
        if outer < 2**31:  # exact sizes, where an FFT could ever run
            outer = _fft_size(max(int(outer), 2 * width))
            total *= _fft_size(max(math.ceil(_UPSAMPLING * outer), 2 * width))
        else:
            total *= _UPSAMPLING * outer
    return total


def grid_bytes(n_grid, n_trans, n_threads):
    """Memory of a transform's grids: the type-3 grid and the FFT grid, for
    each of the transforms finufft runs at once (one per thread)."""
    return 2 * 16 * n_grid * min(n_trans, n_threads)


def check_grid_fits(n_grid, n_trans, n_threads, what):
    """Refuse a transform whose grids would not fit, before finufft allocates
    them."""
    needed = grid_bytes(n_grid, n_trans, n_threads)
    available = available_memory()
    if available is not None and needed > available / 2:
        raise MemoryError(
            f"The nufft backend's grid for {what} would need about "
            f"{needed / 2**30:.3g} GiB (it grows with the inputs' extent times "
            f"weight_scale), but only {available / 2**30:.1f} GiB of memory is "
            "available. Standardise the inputs or use algorithm='direct'."
        )


# -- plans --------------------------------------------------------------------


def plan_transform(finufft, sources, targets, n_trans, eps, n_threads):
    """A type-3 plan from the points ``sources`` to the frequencies
    ``targets`` (lists of contiguous columns), for ``n_trans`` strengths: at
    ``eps``, or where finufft cannot reach it on these points, at the best
    it can."""
    # finufft 2.6 refuses a tolerance below what a transform's condition
    # allows, and prints "check_sigma error: tol=1e-14 is below cond#-limited
    # achievable error 1.4e-14" on the user's stderr (planet's default fit,
    # the DEM's), unless allowed; allowed, it gives its best accuracy
    # silently, as 2.5 did.
    plan = finufft.Plan(
        3,
        len(sources),
        n_trans=n_trans,
        eps=eps,
        isign=1,
        nthreads=n_threads,
        upsampfac=_UPSAMPLING,
        allow_tol_too_small=1,
    )
    _set_points(plan, sources, targets)
    return plan


def _set_points(plan, sources, targets):
    plan.setpts(
        **dict(zip("xyz", sources, strict=False)),
        **dict(zip("stu", targets, strict=False)),
    )


def _batch_size(n_trans, n_values):
    """Strength vectors per execute of a plan: the largest divisor of
    ``n_trans`` whose strengths (or outputs) of ``n_values`` complex values
    fit the budget; a divisor, so that every execute is full."""
    fits = max(1, _STRENGTH_BYTES // (16 * max(n_values, 1)))
    return max(k for k in range(1, n_trans + 1) if n_trans % k == 0 and k <= fits)


def _row_chunks(n_samples, n_components):
    """Row slices of the statistics' chunks, as few as hold at most
    ``_chunk_points(n_components)`` rows each, of about equal size."""
    most = _chunk_points(n_components)
    size = -(-n_samples // -(-n_samples // most))
    return [
        slice(start, min(start + size, n_samples))
        for start in range(0, n_samples, size)
    ]


def _chunk_points(n_components):
    """Most rows of one chunk of the statistics (see ``_CHUNK_POINTS``)."""
    frequencies = min(n_components * (n_components + 1), _MAX_FREQUENCIES)
    return max(_CHUNK_POINTS, _CHUNK_POINTS_PER_FREQUENCY * frequencies)


def _executes(finufft, chunks, targets, strengths, n_trans, eps, n_threads):
    """Yield ``(chunk, first, F)`` for each chunk of points and each batch of
    the ``n_trans`` transforms from them to the frequencies ``targets``.

    ``chunks`` yields ``(chunk, sources)``, the sources a list of contiguous
    columns; F holds the transforms ``first, first + 1, ...`` as rows, and
    ``strengths(chunk, start, stop)`` gives their complex strengths. One plan
    serves every chunk, its points set again for each (a type-3 setpts takes
    both point sets, so each chunk repeats the frequencies' setup).
    """
    plan = batch = None
    for chunk, sources in chunks:
        if plan is None:
            batch = _batch_size(n_trans, max(len(sources[0]), len(targets[0])))
            plan = plan_transform(finufft, sources, targets, batch, eps, n_threads)
        else:
            _set_points(plan, sources, targets)
        for first in range(0, n_trans, batch):
            F = plan.execute(strengths(chunk, first, first + batch))
            yield chunk, first, F.reshape(batch, -1)


# -- statistics ---------------------------------------------------------------


def _pair_bands(n_components, max_frequencies):
    """Row bands ``(start, stop)`` of the Gram's upper triangle, each of at
    most about ``max_frequencies`` frequencies: row i needs the M - i - 1
    differences ``w_i - w_j`` (j > i) and the M - i sums ``w_i + w_j`` (j >= i)."""
    ends = np.cumsum(2 * (n_components - np.arange(n_components)) - 1)
    bands, start = [], 0
    while start < n_components:
        done = ends[start - 1] if start else 0
        stop = int(np.searchsorted(ends, done + max_frequencies, side="right"))
        stop = min(n_components, max(stop, start + 1))
        bands.append((start, stop))
        start = stop
    return bands


def _mirror_upper(matrix):
    """Copy the upper triangle onto the lower, a band of rows at a time (no
    M x M temporary)."""
    n, band = matrix.shape[0], 128
    for start in range(0, n, band):
        stop = min(start + band, n)
        diagonal = matrix[start:stop, start:stop]
        diagonal[...] = np.triu(diagonal) + np.triu(diagonal, 1).T
        matrix[stop:, start:stop] = matrix[start:stop, stop:].T


def _real_product(a, b):
    """``Re(a b)`` without a complex temporary."""
    result = a.real * b.real
    result -= a.imag * b.imag
    return result


def fourier_stats(
    feature_map,
    X,
    Y,
    sample_weight,
    labels=None,
    *,
    y_offset,
    s_offset,
    n_groups=1,
    n_threads=1,
    eps=DEFAULT_EPS,
):
    """The statistics of a sin or cos mapping, by non-uniform FFTs.

    The contract of :func:`rmr_sklearn._base.sufficient_stats`: the same
    :class:`~rmr_sklearn._stats.SufficientStats` as the direct backend, to
    the transform's accuracy. The Gram and the sums of features come from one
    type-3 transform from the points to the frequencies ``w_i ± w_j`` and
    ``w_j`` (one plan per band of rows when M > 2047), with one strength
    vector per group; the cross terms from a second transform to the M
    frequencies ``w_j``, with one strength vector per group and target; the
    sums of weights and targets are summed directly. The rows are taken in
    chunks (at least 2^20 rows, and twice a plan's frequencies: 1.4 million
    at M=850), each plan's points set again for each chunk, so that memory
    does not grow with the number of rows.

    Parameters
    ----------
    feature_map : FeatureMap
        A ``"sin"`` or ``"cos"`` mapping of 1 to 3 features.
    X : ndarray of shape (n_samples, n_features), float32 or float64
        Validated rows, standardised here in float64 as the mapping says.
    Y : ndarray of shape (n_samples, n_targets)
        Targets, float64.
    sample_weight : ndarray of shape (n_samples,) or None
        Non-negative row weights; None means all ones.
    labels : ndarray of shape (n_samples,), default=None
        Group of each row, integers in ``[0, n_groups)``; None sums all rows.
    y_offset : ndarray of shape (n_targets,)
        Reference subtracted from Y before summing.
    s_offset : ndarray of shape (n_components,)
        Reference subtracted from the features before summing.
    n_groups : int, default=1
        Number of groups; a group without rows gets zero statistics.
    n_threads : int, default=1
        finufft's threads.
    eps : float, default=1e-14
        finufft's accuracy, relative to the sum of the weights: Gram entries
        are off by a fraction of ``eps`` times the Gram's largest entry.

    Returns
    -------
    stats : list of SufficientStats
        One per group (one for all rows when ``labels`` is None).

    Raises
    ------
    ImportError
        When finufft is not installed.
    MemoryError
        When the statistics, or the transform's grid (large for raw
        coordinates of a wide extent), would not fit in memory.
    """
    finufft = import_finufft()
    check_applies(feature_map)
    weights = feature_map.weights
    n_samples, n_components, n_targets = X.shape[0], weights.shape[0], Y.shape[1]
    if labels is None:
        n_groups = 1
    check_gram_fits_memory(n_components, n_matrices=n_groups + 4)
    s_offset = np.array(s_offset, dtype=np.float64)
    stats = [SufficientStats.zeros(y_offset, s_offset) for _ in range(n_groups)]
    if n_samples == 0:
        return stats
    n_grid = grid_points(point_halfwidth(feature_map, X), _gram_halfwidth(weights), eps)
    check_grid_fits(n_grid, n_groups * n_targets, n_threads, "the statistics")

    # Every sum is over the rows, a chunk of them at a time: memory does not
    # grow with n (per row, only the inputs are held).
    row_chunks = _row_chunks(n_samples, n_components)
    group_weights = functools.partial(_group_weights, sample_weight, labels)

    def chunks():
        """``(chunk, standardised columns)``, one chunk at a time."""
        for chunk in row_chunks:
            yield chunk, standardised_columns(feature_map, X[chunk])

    _add_target_sums(stats, row_chunks, Y, labels, group_weights)
    phases = phases_of(feature_map)
    _add_gram(
        finufft, feature_map, chunks, group_weights, stats, phases, eps, n_threads
    )
    for group_stats in stats:
        _subtract_offset(group_stats)
    _add_cross(
        finufft, feature_map, chunks(), Y, group_weights, stats, phases, eps, n_threads
    )
    return stats


def _group_weights(sample_weight, labels, chunk, group):
    """The weights of the chunk's rows in ``group`` (0 for the others)."""
    if sample_weight is None:
        w = np.ones(chunk.stop - chunk.start)
    else:
        w = sample_weight[chunk]
    return w if labels is None else np.where(labels[chunk] == group, w, 0.0)


def _add_target_sums(stats, row_chunks, Y, labels, group_weights):
    """Each group's row count, weight, and sums of targets and their squares,
    summed directly, chunk by chunk."""
    y_offset = stats[0].y_offset
    for chunk in row_chunks:
        Yc = Y[chunk] - y_offset
        for group, group_stats in enumerate(stats):
            w = group_weights(chunk, group)
            group_stats.n_samples += (
                w.size
                if labels is None
                else int(np.count_nonzero(labels[chunk] == group))
            )
            group_stats.sum_w += float(w.sum())
            group_stats.sum_y += w @ Yc
            group_stats.yy += w @ (Yc * Yc)


def _add_cross(
    finufft, feature_map, chunks, Y, group_weights, stats, phases, eps, n_threads
):
    """Each group's cross terms ``Σ w s (y - y_offset)``, by one transform to
    the M frequencies with one strength vector per group and target, less
    the features' offset."""
    n_targets = Y.shape[1]
    y_offset, s_offset = stats[0].y_offset, stats[0].s_offset

    def weighted_targets(chunk, start, stop):
        strengths = np.zeros((stop - start, chunk.stop - chunk.start), np.complex128)
        for row, k in zip(strengths, range(start, stop), strict=True):
            w = group_weights(chunk, k // n_targets)
            np.multiply(
                w, Y[chunk, k % n_targets] - y_offset[k % n_targets], out=row.real
            )
        return strengths

    columns = [np.ascontiguousarray(column) for column in feature_map.weights.T]
    turned = _to_half_space(columns)
    for _, first, F in _executes(
        finufft,
        chunks,
        columns,
        weighted_targets,
        len(stats) * n_targets,
        eps,
        n_threads,
    ):
        for k, row in enumerate(F, start=first):
            _from_half_space(row, turned)
            group_stats = stats[k // n_targets]
            group_stats.cross[:, k % n_targets] += real_part(
                row * phases, feature_map.activation
            )
    for group_stats in stats:
        group_stats.cross -= np.outer(s_offset, group_stats.sum_y)


def _add_gram(
    finufft, feature_map, chunks, group_weights, stats, phases, eps, n_threads
):
    """Add to the groups' ``gram`` and ``sum_s`` those of S itself (the
    offsets come later), from the ``chunks()`` of points: one plan per band of
    the Gram's rows, with the frequencies ``w_i - w_j`` and ``w_i + w_j``
    above the diagonal, ``2 w_i`` on it, and, in the first band, the ``w_j``
    of the sums of features. The groups' ``sum_w`` are already summed."""
    activation, weights = feature_map.activation, feature_map.weights
    n_components, n_features = weights.shape
    sign = -1.0 if activation == "sin" else 1.0

    def strengths(chunk, start, stop):
        strengths = np.zeros((stop - start, chunk.stop - chunk.start), np.complex128)
        for row, group in zip(strengths, range(start, stop), strict=True):
            row.real = group_weights(chunk, group)
        return strengths

    for band, (start, stop) in enumerate(_pair_bands(n_components, _MAX_FREQUENCIES)):
        above = (
            np.arange(start, n_components)[None, :] > np.arange(start, stop)[:, None]
        )
        rows, columns = np.nonzero(above)
        rows += start
        columns += start
        diagonal = np.arange(start, stop)
        targets = [
            np.concatenate(
                [
                    weights[rows, k] - weights[columns, k],
                    weights[rows, k] + weights[columns, k],
                    2 * weights[diagonal, k],
                    weights[:, k] if band == 0 else [],
                ]
            )
            for k in range(n_features)
        ]
        turned = _to_half_space(targets)
        difference_phases = phases[rows] * phases[columns].conj()
        sum_phases = phases[rows] * phases[columns]
        n_pairs, on_diagonal = (
            rows.size,
            slice(2 * rows.size, 2 * rows.size + diagonal.size),
        )
        del rows, columns
        for group_stats in stats:
            # The difference term of the diagonal is F(0) = Σ w, exactly.
            group_stats.gram[diagonal, diagonal] = 0.5 * group_stats.sum_w
        for _, first, F in _executes(
            finufft, chunks(), targets, strengths, len(stats), eps, n_threads
        ):
            for group_stats, row in zip(stats[first:], F, strict=False):
                _from_half_space(row, turned)
                values = _real_product(row[n_pairs : 2 * n_pairs], sum_phases)
                values *= sign
                values += _real_product(row[:n_pairs], difference_phases)
                values *= 0.5
                group_stats.gram[start:stop, start:][above] += values
                squares = _real_product(row[on_diagonal], phases[diagonal] ** 2)
                group_stats.gram[diagonal, diagonal] += 0.5 * sign * squares
                if band == 0:
                    group_stats.sum_s += real_part(
                        row[on_diagonal.stop :] * phases, activation
                    )


def _subtract_offset(stats):
    """Make ``gram`` and ``sum_s``, computed in the upper triangle for S, those
    of ``S - s_offset``: ``G - s oᵀ - o sᵀ + sum_w o oᵀ = G - u oᵀ - o uᵀ``
    with ``u = s - sum_w o / 2``, a band of rows at a time, then mirror the
    upper triangle (a symmetric result, as the direct backend's)."""
    gram, offset = stats.gram, stats.s_offset
    half = stats.sum_s - 0.5 * stats.sum_w * offset
    n, band = gram.shape[0], 128
    for start in range(0, n, band):
        stop = min(start + band, n)
        gram[start:stop] -= np.outer(half[start:stop], offset)
        gram[start:stop] -= np.outer(offset[start:stop], half)
    _mirror_upper(gram)
    stats.sum_s -= stats.sum_w * offset


# -- cost model -----------------------------------------------------------------


def _fourier_work(n_samples, feature_map, halfwidth, n_targets, n_groups, eps):
    """:func:`fourier_stats`'s work, per term of its cost model (the kernel's
    terms in units of the default eps's kernel)."""
    n_components, n_features = feature_map.weights.shape
    n_bands = len(_pair_bands(n_components, _MAX_FREQUENCIES))
    # Every chunk of rows sets every plan's points and frequencies again.
    n_chunks = -(-n_samples // _chunk_points(n_components))
    n_transforms = n_bands * n_groups + n_groups * n_targets
    # The Gram's plans: M² + M frequencies; the cross terms' plan: M.
    n_frequencies = n_components * (n_components + 2)
    n_grid = grid_points(halfwidth, _gram_halfwidth(feature_map.weights), eps)
    kernel = (_kernel_width(eps) / _kernel_width(DEFAULT_EPS)) ** n_features
    return {
        "plan": n_chunks * (n_bands + 1),
        "plan_point": n_samples * (n_bands + 1),
        "plan_frequency": n_chunks * n_frequencies,
        "spread": kernel * n_samples * n_transforms,
        "interpolate": n_chunks
        * kernel
        * n_components
        * ((n_components + 1) * n_groups + n_groups * n_targets),
        "fft": n_chunks * n_transforms * n_grid * math.log2(max(n_grid, 2.0)),
    }


def fourier_seconds(
    n_samples,
    feature_map,
    halfwidth,
    *,
    n_targets=1,
    n_groups=1,
    n_threads=1,
    eps=DEFAULT_EPS,
):
    """Estimated seconds of :func:`fourier_stats`.

    Parameters
    ----------
    n_samples : int
    feature_map : FeatureMap
    halfwidth : ndarray of shape (n_features,)
        The standardised points' half-widths (:func:`point_halfwidth`).
    n_targets, n_groups, n_threads : int, default=1
    eps : float, default=1e-14

    Returns
    -------
    seconds : float
    """
    work = _fourier_work(n_samples, feature_map, halfwidth, n_targets, n_groups, eps)
    cost = _FOURIER_COST[feature_map.n_features]
    seconds = sum(cost[term] * units for term, units in work.items())
    return seconds / (1 + _FOURIER_THREAD_GAIN * (n_threads - 1))


def stats_seconds(
    feature_map, X, *, n_targets=1, n_groups=1, n_threads=1, eps=DEFAULT_EPS
):
    """:func:`fourier_seconds` for the statistics of rows ``X``, or None where
    this backend cannot compute them (another activation, no finufft, no
    rows, or a transform grid too large for memory: raw coordinates of a wide
    extent). Nothing is allocated."""
    if not fourier_applies(feature_map) or X.shape[0] == 0:
        return None
    try:
        import_finufft()
    except ImportError:
        return None
    point_widths = point_halfwidth(feature_map, X)
    n_grid = grid_points(point_widths, _gram_halfwidth(feature_map.weights), eps)
    available = available_memory()
    if available is not None and (
        grid_bytes(n_grid, n_groups * n_targets, n_threads) > available / 2
    ):
        return None
    return fourier_seconds(
        X.shape[0],
        feature_map,
        point_widths,
        n_targets=n_targets,
        n_groups=n_groups,
        n_threads=n_threads,
        eps=eps,
    )
