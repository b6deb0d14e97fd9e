"""Bundle detection on plate-tilt arrays (pure numpy, vectorised over time).

Paper: Wei et al., Fig. 4 caption: "plates are considered as a bundle if the tilting angle
gradient is positive and larger than the perturbation amplitude".

The rule, pinned down
---------------------
Plates are indexed left to right, hinge ``n`` at ``x = n d``; ``theta_n`` is measured from
the +x horizontal, so ``theta_n < pi/2`` leans right (towards plate ``n+1``) and
``theta_n > pi/2`` leans left.  The tip gap of cell ``n`` is, to first order about the
vertical, ``d + cos(theta_{n+1}) - cos(theta_n) ~ d - (theta_{n+1} - theta_n)``: the two
plates of a cell lean *towards each other* exactly when the discrete tilt gradient
``theta_{n+1} - theta_n`` is positive.  So plates ``n`` and ``n+1`` are linked when

    theta_{(n+1) mod N} - theta_n > threshold,

and a bundle is a maximal run of linked neighbours (periodic).  A plate with no link is a
bundle of size 1 (a single plate).  Because the gradients sum to zero around the ring, at
least one link is always missing when ``threshold >= 0``, so bundles are well defined.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Bundles:
    """Bundles of a (T, N) tilt history."""

    linked: np.ndarray  #: (T, N) bool, plate n linked to plate n+1 mod N
    bundle_id: np.ndarray  #: (T, N) int, 0..n_bundles-1 in order of the first plate (periodic wrap merged)
    bundle_size: np.ndarray  #: (T, N) int, size of the bundle each plate belongs to
    bundle_count: np.ndarray  #: (T, N+1) int, number of bundles of each size (index = size; 0 unused)
    n_bundles: np.ndarray  #: (T,) int


def linked_pairs(theta, threshold: float) -> np.ndarray:
    """(T, N) bool: plates n and n+1 (mod N) lean towards each other by more than ``threshold``."""
    th = np.atleast_2d(np.asarray(theta, float))
    return (np.roll(th, -1, axis=-1) - th) > threshold


def detect(theta, threshold: float) -> Bundles:
    """Bundles of every row of ``theta`` (T, N) (a 1-D array is one time).

    Parameters
    ----------
    theta : array (T, N) or (N,)
        Tilts from the horizontal, radians.
    threshold : float
        Minimum tilt gradient (rad) for a link (the paper: the perturbation amplitude).
    """
    if threshold < 0:
        raise ValueError(f"threshold: must be >= 0, got {threshold!r}")
    link = linked_pairs(theta, threshold)
    T, N = link.shape
    # plate n starts a bundle when it is not linked to plate n-1
    start = ~np.roll(link, 1, axis=1)
    ids = np.cumsum(start, axis=1) - 1  # plates before the first start get -1
    nb = start.sum(axis=1)  # >= 1 always (see module docstring)
    # plates before the first start belong to the last bundle of the row (periodic wrap)
    ids = np.where(ids < 0, (nb - 1)[:, None], ids)
    flat = ids + (np.arange(T) * N)[:, None]
    sizes = np.bincount(flat.ravel(), minlength=T * N).reshape(T, N)
    plate_size = np.take_along_axis(sizes, ids, axis=1)
    count = np.zeros((T, N + 1), dtype=np.int64)
    rows = np.repeat(np.arange(T), N)
    np.add.at(count, (rows, sizes.ravel()), 1)
    count[:, 0] = 0
    return Bundles(linked=link, bundle_id=ids.astype(np.int32), bundle_size=plate_size.astype(np.int32),
                   bundle_count=count, n_bundles=nb.astype(np.int32))


def size_histogram_peak(count: np.ndarray) -> np.ndarray:
    """Per size, the largest number of bundles of that size at any time (count: (T, S))."""
    return np.max(np.asarray(count), axis=0)


def largest_bundle(bundle_size: np.ndarray) -> np.ndarray:
    """(T,) size of the largest bundle at each time."""
    return np.max(np.atleast_2d(bundle_size), axis=1)


def front_positions(bundle_size, origin: float, min_size: int) -> tuple[np.ndarray, np.ndarray]:
    """Distance (in plates) from ``origin`` of the farthest plate in a bundle of >= ``min_size``.

    ``origin`` is a position on the plate index axis (a cell centre is ``n + 0.5``).  Each side
    (increasing / decreasing index) is searched over half the ring; returns ``(right, left)``
    arrays (T,) with NaN where no plate of that side is in such a bundle.
    """
    bs = np.atleast_2d(bundle_size)
    T, N = bs.shape
    idx = np.arange(N)
    dist_r = np.mod(idx - origin, N)  # distance going right
    dist_l = np.mod(origin - idx, N)
    inb = bs >= min_size
    half = N / 2.0
    r = np.where(inb & (dist_r <= half), dist_r[None, :], -np.inf).max(axis=1)
    lft = np.where(inb & (dist_l < half), dist_l[None, :], -np.inf).max(axis=1)
    return np.where(np.isfinite(r), r, np.nan), np.where(np.isfinite(lft), lft, np.nan)
