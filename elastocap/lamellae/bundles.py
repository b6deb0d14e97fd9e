"""Bundle detection on plate-tilt arrays (pure numpy, vectorised over time).

The rule (the same in every scene; :func:`rule_comment` states it in the archives)
--------------------------------------------------------------------------------
Plates are indexed left to right, hinge ``n`` at ``x = n d`` (``d = D/L``); ``theta_n`` is
measured from the +x horizontal.  Cell ``n`` lies between plates ``n`` and ``n+1 mod N``; the
distance between their free tips is (paper, Eq. pin_a)

    2 a_n = |(d + cos theta_{n+1} - cos theta_n, sin theta_{n+1} - sin theta_n)|

(units L), which is ``d`` for vertical plates and for any uniform tilt of the array.  Plates
``n`` and ``n+1`` are *linked* when

    2 a_n < (1 - GAP_FRACTION) d          (their tips have closed by 5 % of the spacing)

or when the cell is in the contact set (``contact[t, n]``: the tips touch; passed by runs
whose integrator models contact).  A bundle is a maximal run of linked neighbours (periodic);
a plate with no link is a bundle of size 1.  The rule is geometric: it does not depend on the
perturbation amplitude of a run, unlike the Fig. 4 caption's rule ("tilt gradient positive and
larger than the perturbation amplitude"), which with a 5 % random perturbation
(``drying_random``) sees no bundle until tightening bundles cross 0.0785 rad, tens of tau_m
after they have formed.  Since the x-components of the tip vectors sum to ``N d`` around the
ring, some ``2 a_n >= d``: without contact at least one link is always missing.

GAP_FRACTION: the final patterns of the scenes (``controlled`` at every V/d of Fig. 4,
``drying_random``) are the same for any value in [0.02, 0.3]; it only decides how early a
closing cell counts.  0.05 is far above the tilt noise of a stable vertical array (which decays)
and above Fig. 4's initial perturbation (a tip moved by 0.1 % of pi/2 L = 0.6 % of d at d = 0.25),
and small enough to see the dimers of the onset within 1-2 tau_m
(``python -m pipeline.stages.bundles --doc`` tabulates the sensitivity).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: linked when the tip distance 2 a_n < (1 - GAP_FRACTION) d (see the module docstring)
GAP_FRACTION = 0.05


def rule_comment(gap_fraction: float = GAP_FRACTION) -> str:
    """One-paragraph statement of the rule, for the archives' ``comment`` attributes."""
    return (f"bundle rule (elastocap.lamellae.bundles): plates n and n+1 (cell n, periodic) are linked when "
            f"the distance between their free tips 2a_n = |(d + cos theta_(n+1) - cos theta_n, "
            f"sin theta_(n+1) - sin theta_n)| (units L, Eq. pin_a) is below (1 - {gap_fraction:g}) d, or when "
            f"the cell is in the contact set; a bundle is a maximal run of linked neighbours, a plate without "
            f"links a bundle of size 1; independent of the perturbation amplitude")


@dataclass(frozen=True)
class Bundles:
    """Bundles of a (T, N) tilt history."""

    linked: np.ndarray  #: (T, N) bool, plate n linked to plate n+1 mod N
    bundle_id: np.ndarray  #: (T, N) int, 0..n_bundles-1 in order of the first plate (periodic wrap merged)
    bundle_size: np.ndarray  #: (T, N) int, size of the bundle each plate belongs to
    bundle_count: np.ndarray  #: (T, N+1) int, number of bundles of each size (index = size; 0 unused)
    n_bundles: np.ndarray  #: (T,) int


def tip_distance(theta, d) -> np.ndarray:
    """(T, N) distance 2 a_n between the free tips of plates n and n+1 mod N (units L, Eq. pin_a)."""
    th = np.atleast_2d(np.asarray(theta, float))
    c, s = np.cos(th), np.sin(th)
    return np.hypot(d + np.roll(c, -1, axis=-1) - c, np.roll(s, -1, axis=-1) - s)


def linked_pairs(theta, d, contact=None, gap_fraction: float = GAP_FRACTION) -> np.ndarray:
    """(T, N) bool: plates n and n+1 (mod N) are linked (module docstring)."""
    link = tip_distance(theta, d) < (1.0 - gap_fraction) * d
    if contact is not None:
        contact = np.asarray(contact).astype(bool)
        if contact.ndim == 1:
            contact = contact[None, :]
        if contact.shape[-1] != link.shape[-1] or contact.shape[0] not in (1, link.shape[0]):
            raise ValueError(f"contact: expected a (T, N) = {link.shape} (or (N,)) mask over cells, "
                             f"got shape {contact.shape}")
        link = link | contact
    return link


def detect(theta, d, contact=None, *, gap_fraction: float = GAP_FRACTION) -> Bundles:
    """Bundles of every row of ``theta`` (T, N) (a 1-D array is one time).

    Parameters
    ----------
    theta : array (T, N) or (N,)
        Tilts from the horizontal, radians.
    d : float
        Hinge spacing D / L.
    contact : bool array (T, N) or (N,), optional
        Contact set: ``contact[t, n]`` when the tips of plates n and n+1 touch (links them
        whatever their distance).
    gap_fraction : float
        The rule's parameter (default :data:`GAP_FRACTION`; the scenes all use the default).
    """
    if not (np.isfinite(d) and d > 0):
        raise ValueError(f"d: must be a positive spacing D/L, got {d!r}")
    if not 0 < gap_fraction < 1:
        raise ValueError(f"gap_fraction: must lie in (0, 1), got {gap_fraction!r}")
    link = linked_pairs(theta, d, contact, gap_fraction)
    T, N = link.shape
    # plate n starts a bundle when it is not linked to plate n-1
    start = ~np.roll(link, 1, axis=1)
    closed = ~start.any(axis=1)  # every cell linked (possible only through contact): one bundle
    start[closed, 0] = True
    ids = np.cumsum(start, axis=1) - 1  # plates before the first start get -1
    nb = start.sum(axis=1)  # >= 1 always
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
