r"""Clusters of pillar tips: detection, gaps, shape (Sec. III.C, Figs 6d-g and 7).

Rule (independent of contact and of the size of the initial perturbation)
---------------------------------------------------------------------------
Two pillars whose bases are lattice neighbours (side or diagonal) are *bonded* when their
tips have moved so close that the tip distance is below ``contraction`` spacings (default
0.8: side neighbours have covered a fifth of the way towards each other, some ten times the
perturbations the scenes start from, so the weakly collapsed equilibria just below the
critical volume count; diagonal neighbours, sqrt(2) apart at the start, bond only inside a
tight cluster, so that parallel dimers are not merged through their diagonals).  A cluster
is a connected group of bonded pillars in which every member has moved towards the group's
common point (its displacement has a positive component towards the centroid of the group's
tips); lone pillars belong to no cluster (id -1).  The rule measures geometry relative to
the lattice, so the same final state is called the same whatever the amplitude of the
perturbation that led to it, and tips that stop short of contact (Sec. 4 of issue 13) still
form a cluster.

Fourfold shape (independent of the size of the perturbation and of how far the cluster has
contracted): the four tip centres, ordered by angle about their centroid, form a quadrilateral
with diagonals ``d1 >= d2``, sides ``s_1..s_4`` and interior angles ``theta_1..theta_4``.

* Sides, relative to their own mean: ``r_s = (s_max - s_min) / mean(s)``.  With ``r_s >=
  square_tol`` the quadrilateral is *irregular* (e.g. a rectangle: two dimers side by side,
  whether far apart or held at contact a gap apart).
* Otherwise (four equal sides) the shape is told by the quadrilateral's own smallest interior
  angle ``theta_min`` (for a rhombus ``2 arctan(d2/d1)``): a *rhombus* when ``theta_min <
  RHOMBUS_ANGLE`` (75 deg), a *square* otherwise.  Why 75 deg: the paper's rhombus (Sec.
  III.C: "stable against shear deformations", frictionless tips) is the square of touching tips
  sheared until the tips of its short diagonal touch as well, two equilateral triangles with
  ``theta_min = 60`` deg; 75 deg is half-way between it and the square (90 deg).  The angle is a
  property of the shape alone (unchanged when the cluster contracts further or is scaled), and
  a random start of amplitude ``a`` moves it by ~``a / side`` rad (0.005 D on a side of 0.2 D:
  1.4 deg), far below the 15 deg margin.

The former rules divided by the shortening *from the lattice* instead: ``q_d = (d1 - d2) /
(2 sqrt 2 - d1 - d2) < square_tol`` for the diagonals (still returned as ``'mismatch'``) and
``q_s = (s_max - s_min) / (2 - s_max - s_min)`` for the sides (``'side_mismatch'``).  For a
cluster in contact those shortenings are ~2.3 and ~1.6, while the whole rhombus/square
difference is at most ``(sqrt 3 - 1) s`` ~ 0.12 (``s`` the contact distance of two tips) and a
rectangle of two dimers held 0.085 D apart differs from a square by 0.07 in its sides: the
former rules called both a square (issue 13; docs/pillars-dynamics.md).  The paper: rhombi
are the more likely, being stable against shear when friction is neglected.

Comparing final assignments (issue 13, "a fast preset whose final cluster assignment matches
the default's"): an assignment is a *partition* of the pillars (the cluster labels carry no
meaning, lone pillars are blocks of one; :func:`canonical_partition`).  Where the initial
state is symmetric under a symmetry of the lattice (the boundary tilt is, a perturbation below
the runs' errors is not resolved), the dynamics cannot tell its mirror images apart: a run
that ends in the mirror image of another's partition has reached the same final state.  Two
assignments are therefore the same when some symmetry ``g`` of the lattice
(:func:`lattice_symmetries`: D4 of a square array, D2 of a rectangle) that leaves both initial
states unchanged within a tolerance (:func:`state_symmetries`) maps one partition onto the
other (:func:`matching_symmetry`).  With a perturbation large against the tolerance only the
identity is left and the comparison is the plain one.

Everything is vectorised over pillars; the connected components use scipy.sparse.csgraph.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from .mesh import PillarArray, pillar_bases

#: smallest interior angle (deg) below which four equal sides make a rhombus: half-way between
#: the square (90) and the rhombus of touching frictionless tips (60; module docstring)
RHOMBUS_ANGLE = 75.0

__all__ = ["RHOMBUS_ANGLE", "FOURFOLD_CONTACTS", "ClusterSettings", "neighbour_pairs", "cluster_ids", "cluster_history", "fourfold_shapes",
           "fourfold_contact",
           "join_times", "ring_index", "first_join_times", "front_by_ring", "arrested_clusters",
           "LatticeSymmetry", "lattice_symmetries", "state_symmetries", "canonical_partition", "map_ids",
           "matching_symmetry", "same_partition"]


@dataclass(frozen=True)
class ClusterSettings:
    """``contraction``: bond when the tip distance < contraction spacings (0 < c < 1);
    ``square_tol``: spread of a fourfold cluster's sides over their mean below which they
    count as equal (module docstring; the diagonals are judged by the smallest interior angle
    against :data:`RHOMBUS_ANGLE`)."""

    contraction: float = 0.8
    square_tol: float = 0.1

    def __post_init__(self):
        if not 0.0 < self.contraction < 1.0:
            raise ValueError("contraction must lie in (0, 1)")
        if not 0.0 < self.square_tol < 1.0:
            raise ValueError("square_tol must lie in (0, 1)")


def neighbour_pairs(array: PillarArray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pairs ``(i, j)`` (i < j) of pillars with base distance <= sqrt(2), and that distance."""
    b = pillar_bases(array)
    i, j = np.triu_indices(array.n_pillars, 1)
    d = np.linalg.norm(b[i] - b[j], axis=1)
    keep = d <= np.sqrt(2.0) + 1e-9
    return i[keep], j[keep], d[keep]


def cluster_ids(array: PillarArray, X: np.ndarray, settings: ClusterSettings = ClusterSettings(),
                pairs=None) -> np.ndarray:
    """Cluster id of every pillar, shape (N,): the smallest pillar index of its cluster, or -1.

    ``X``: tip displacements (N, 2) in units of D."""
    n = array.n_pillars
    X = np.asarray(X, float).reshape(n, 2)
    i, j, b = neighbour_pairs(array) if pairs is None else pairs
    c = pillar_bases(array) + X
    d = np.linalg.norm(c[i] - c[j], axis=1)
    bond = d < settings.contraction
    ids = np.full(n, -1)
    if not np.any(bond):
        return ids
    g = coo_matrix((np.ones(int(bond.sum())), (i[bond], j[bond])), shape=(n, n))
    _, lab = connected_components(g, directed=False)
    size = np.bincount(lab, minlength=lab.max() + 1)
    # every member must have moved towards the group's tip centroid
    cent = np.zeros((lab.max() + 1, 2))
    np.add.at(cent, lab, c)
    cent /= size[:, None]
    towards = np.einsum("ij,ij->i", X, cent[lab] - pillar_bases(array)) > 0.0
    ok = np.ones(lab.max() + 1, bool)
    np.logical_and.at(ok, lab, towards)
    member = (size[lab] >= 2) & ok[lab]
    first = np.full(lab.max() + 1, n)
    np.minimum.at(first, lab, np.arange(n))
    ids[member] = first[lab[member]]
    return ids


def cluster_history(array: PillarArray, X_t: np.ndarray, settings: ClusterSettings = ClusterSettings()
                    ) -> dict:
    """Cluster ids, size counts and intra-cluster gaps along a trajectory ``X_t`` (T, N, 2).

    Returns ``ids`` (T, N); ``counts`` (T, N) with ``counts[t, s-1]`` the number of clusters of
    size ``s`` (size 1: pillars in no cluster); ``gap`` (T, N): each pillar's smallest
    tip-to-tip gap (edge to edge, D) to another member of its cluster (NaN outside clusters);
    ``largest`` (T,) the largest cluster size."""
    X_t = np.asarray(X_t, float)
    T, n = X_t.shape[:2]
    pairs = neighbour_pairs(array)
    ids = np.stack([cluster_ids(array, X_t[k], settings, pairs) for k in range(T)])
    counts = np.zeros((T, n), np.int64)
    gap = np.full((T, n), np.nan)
    b = pillar_bases(array)
    rho = array.tip_radius
    for k in range(T):
        lab = ids[k]
        singles = int(np.sum(lab < 0))
        counts[k, 0] = singles
        sizes = np.bincount(lab[lab >= 0], minlength=n)
        sizes = sizes[sizes > 0]
        if sizes.size:
            counts[k] += np.bincount(sizes - 1, minlength=n)[:n] * (np.arange(n) > 0)
        c = b + X_t[k]
        same = (lab[:, None] == lab[None, :]) & (lab[:, None] >= 0)
        np.fill_diagonal(same, False)
        if np.any(same):
            d = np.linalg.norm(c[:, None, :] - c[None, :, :], axis=-1) - 2 * rho
            d = np.where(same, d, np.inf)
            m = d.min(axis=1)
            gap[k] = np.where(np.isfinite(m), m, np.nan)
    largest = np.array([np.max(np.bincount(l[l >= 0])) if np.any(l >= 0) else 1 for l in ids])
    return {"ids": ids, "counts": counts, "gap": gap, "largest": largest}


def fourfold_shapes(array: PillarArray, X: np.ndarray, ids: np.ndarray,
                    settings: ClusterSettings = ClusterSettings()) -> list[dict]:
    """Shape of every fourfold cluster: ``{'id', 'members', 'diagonals', 'mismatch' (q_d) and
    'side_mismatch' (q_s) (the former rules' ratios), 'side_spread' (r_s), 'angle' (smallest
    interior angle, deg),
    'side_gap' (largest edge-to-edge gap along a side, D), 'side_gaps' (the four sides' gaps, in
    order around the quadrilateral), 'ring', 'shape'}`` with ``shape``
    'square', 'rhombus' or 'irregular' (module docstring) and ``ring`` the smallest ring index
    of its members (0: a member next to a wall)."""
    c = pillar_bases(array) + np.asarray(X, float).reshape(-1, 2)
    ring = ring_index(array)
    out = []
    for cid in np.unique(ids[ids >= 0]):
        mem = np.nonzero(ids == cid)[0]
        if mem.size != 4:
            continue
        p = c[mem]
        m = p.mean(axis=0)
        order = np.argsort(np.arctan2(p[:, 1] - m[1], p[:, 0] - m[0]))
        q = p[order]
        d1, d2 = sorted((float(np.linalg.norm(q[0] - q[2])), float(np.linalg.norm(q[1] - q[3]))), reverse=True)
        sides = np.linalg.norm(q - np.roll(q, -1, axis=0), axis=1)
        q_d = (d1 - d2) / max(2.0 * np.sqrt(2.0) - d1 - d2, 1e-12)
        q_s = float((sides.max() - sides.min()) / max(2.0 - sides.max() - sides.min(), 1e-12))
        e_in, e_out = np.roll(q, 1, axis=0) - q, np.roll(q, -1, axis=0) - q
        cosang = np.einsum("ij,ij->i", e_in, e_out) / np.maximum(
            np.linalg.norm(e_in, axis=1) * np.linalg.norm(e_out, axis=1), 1e-300)
        angle = float(np.degrees(np.arccos(np.clip(cosang, -1.0, 1.0))).min())
        r_s = float((sides.max() - sides.min()) / max(sides.mean(), 1e-12))
        if r_s >= settings.square_tol:
            shape = "irregular"  # e.g. a rectangle: two dimers side by side (equal diagonals)
        else:
            shape = "rhombus" if angle < RHOMBUS_ANGLE else "square"
        out.append({"id": int(cid), "members": mem.tolist(), "diagonals": (d1, d2),
                    "mismatch": float(q_d), "side_mismatch": q_s, "side_spread": r_s, "angle": angle,
                    "side_gap": float(sides.max() - 2.0 * array.tip_radius),
                    "side_gaps": tuple(float(g) for g in sides - 2.0 * array.tip_radius),
                    "sides": (float(sides.min()), float(sides.max())),
                    "ring": int(ring[mem].min()), "shape": shape})
    return out


#: contact states of a fourfold cluster (:func:`fourfold_contact`)
FOURFOLD_CONTACTS = ("touching", "dimers", "loose")


def fourfold_contact(side_gaps, member_gaps, touch: float) -> str:
    """How the four tips of a fourfold cluster touch, from edge-to-edge gaps (D) alone:
    ``'touching'`` when every side of the tip quadrilateral (``side_gaps``, the four values of
    :func:`fourfold_shapes`) is at most ``touch`` (a closed ring of contacts: the paper's
    clusters, Sec. III.C), ``'dimers'`` when every member touches some fellow member
    (``member_gaps``: each member's smallest gap to another member, the archive's
    ``cluster_gap``) but the ring is open (e.g. two touching dimers side by side), ``'loose'``
    otherwise (some tip touches no fellow member: four tips that moved towards a common point
    and stopped short of contact).  ``touch`` is a distance scale of the contact model (the
    tip repulsion holds touching tips a gap ``repulsion_range * 2 rho`` apart)."""
    side_gaps = np.asarray(side_gaps, float)
    member_gaps = np.asarray(member_gaps, float)
    if side_gaps.shape != (4,) or member_gaps.shape != (4,):
        raise ValueError("a fourfold cluster has four sides and four members")
    if np.all(side_gaps <= touch):
        return "touching"
    if np.all(member_gaps <= touch):  # NaN (no fellow member) compares False: not touching
        return "dimers"
    return "loose"


def ring_index(array: PillarArray) -> np.ndarray:
    """Distance of every pillar from the nearest wall in rows: 0 for the boundary row."""
    b = pillar_bases(array)
    i = np.floor(b[:, 0]).astype(int)
    j = np.floor(b[:, 1]).astype(int)
    return np.minimum.reduce([i, j, array.nx - 1 - i, array.ny - 1 - j])


def join_times(t: np.ndarray, ids: np.ndarray) -> np.ndarray:
    """Time from which each pillar stays in a cluster to the end of the trajectory (NaN if it
    is not in a cluster at the end)."""
    t = np.asarray(t, float)
    inside = ids >= 0
    out = np.full(ids.shape[1], np.nan)
    for k in range(ids.shape[1]):
        if not inside[-1, k]:
            continue
        outside = np.nonzero(~inside[:, k])[0]
        out[k] = t[outside[-1] + 1] if outside.size else t[0]
    return out


def first_join_times(t: np.ndarray, ids: np.ndarray) -> np.ndarray:
    """Time at which each pillar first belongs to a cluster (NaN: never), shape (N,)."""
    t = np.asarray(t, float)
    inside = np.asarray(ids) >= 0
    any_in = inside.any(axis=0)
    k = np.argmax(inside, axis=0)
    return np.where(any_in, t[k], np.nan)


def front_by_ring(array: PillarArray, t: np.ndarray, ids: np.ndarray) -> dict:
    """Where coalescence starts and how it moves: per ring (0: next to a wall) the number of
    pillars, how many ever join a cluster, the earliest and the median first-join time.

    ``boundary_first`` is True when the earliest first-join time increases (weakly) from
    ring 0 inwards over the rings where some pillar joined and ring 0 joined strictly
    before the innermost such ring; None with fewer than two rings that joined."""
    ring = ring_index(array)
    tf = first_join_times(t, ids)
    rings = np.arange(int(ring.max()) + 1)
    n = np.array([int(np.sum(ring == r)) for r in rings])
    joined = np.array([int(np.sum(np.isfinite(tf[ring == r]))) for r in rings])
    earliest = np.array([np.nanmin(tf[ring == r]) if j else np.nan for r, j in zip(rings, joined)])
    median = np.array([np.nanmedian(tf[ring == r]) if j else np.nan for r, j in zip(rings, joined)])
    ok = np.isfinite(earliest)
    if ok.sum() < 2:
        first = None
    else:
        e = earliest[ok]
        first = bool(np.all(np.diff(e) >= 0.0) and e[0] < e[-1])
    return {"ring": rings, "pillars": n, "joined": joined, "earliest": earliest, "median": median,
            "first_join_time": tf, "boundary_first": first}


def arrested_clusters(array: PillarArray, X: np.ndarray, ids: np.ndarray) -> list[dict]:
    """Every cluster of a (final) state: ``{'id', 'size', 'ring' (smallest member ring),
    'gap_min', 'gap_mean'}``, the edge-to-edge tip gaps (D) between members that are lattice
    neighbours (side or diagonal), i.e. how far short of contact the cluster stopped."""
    c = pillar_bases(array) + np.asarray(X, float).reshape(-1, 2)
    ids = np.asarray(ids)
    ring = ring_index(array)
    i, j, _ = neighbour_pairs(array)
    same = (ids[i] == ids[j]) & (ids[i] >= 0)
    g = np.linalg.norm(c[i] - c[j], axis=1) - 2.0 * array.tip_radius
    # each pillar's gap to its nearest fellow member (inf: none among its lattice neighbours)
    near = np.full(array.n_pillars, np.inf)
    np.minimum.at(near, i[same], g[same])
    np.minimum.at(near, j[same], g[same])
    out = []
    for cid in np.unique(ids[ids >= 0]):
        mem = np.nonzero(ids == cid)[0]
        gm = near[mem][np.isfinite(near[mem])]
        out.append({"id": int(cid), "size": int(mem.size), "ring": int(ring[mem].min()),
                    "gap_min": float(gm.min()) if gm.size else float("nan"),
                    "gap_mean": float(gm.mean()) if gm.size else float("nan")})
    return out


# ----------------------------------------------------------------------------------------
# comparing final assignments: partitions modulo the lattice's symmetries

#: the eight orthogonal maps of the square onto itself, acting on displacements (x, y); those
#: of a rectangle (D2) first, so that a match is named by the simplest map that makes it
_SQUARE_MAPS = (
    ("identity", ((1, 0), (0, 1))), ("mirror x", ((-1, 0), (0, 1))), ("mirror y", ((1, 0), (0, -1))),
    ("rotation 180", ((-1, 0), (0, -1))), ("diagonal", ((0, 1), (1, 0))), ("antidiagonal", ((0, -1), (-1, 0))),
    ("rotation 90", ((0, -1), (1, 0))), ("rotation 270", ((0, 1), (-1, 0))),
)


@dataclass(frozen=True, eq=False)
class LatticeSymmetry:
    """A symmetry of the array of bases: ``R`` (2x2, orthogonal) maps displacements and base
    offsets from the array's centre; the base of pillar ``k`` goes to that of ``perm[k]``.  A
    state ``X`` (N, 2) is mapped to ``Y`` with ``Y[perm[k]] = R X[k]``.  ``name``: e.g.
    ``'mirror x'`` (x -> -x)."""

    name: str
    R: np.ndarray
    perm: np.ndarray


def lattice_symmetries(array: PillarArray) -> list[LatticeSymmetry]:
    """The symmetries of the ``nx x ny`` lattice of bases (and of its walls): the eight of D4
    for a square array, the four of D2 (identity, the two mirrors, the half turn) otherwise;
    the identity first."""
    b = pillar_bases(array)
    c = 0.5 * np.array([array.nx, array.ny], float)
    out = []
    for name, R in _SQUARE_MAPS:
        R = np.array(R, float)
        img = (b - c) @ R.T + c - 0.5
        ij = np.rint(img)
        if (np.max(np.abs(img - ij)) > 1e-9 or ij[:, 0].min() < 0 or ij[:, 0].max() > array.nx - 1
                or ij[:, 1].min() < 0 or ij[:, 1].max() > array.ny - 1):
            continue
        out.append(LatticeSymmetry(name, R, (ij[:, 1] * array.nx + ij[:, 0]).astype(int)))
    return out


def state_symmetries(array: PillarArray, X: np.ndarray, tol: float,
                     symmetries: list[LatticeSymmetry] | None = None) -> list[LatticeSymmetry]:
    """The lattice symmetries that map the tip displacements ``X`` (N, 2; units of D) onto
    themselves within ``tol`` (largest tip distance, D): the symmetries a run of that initial
    state cannot break by more than its errors (``tol`` ~ those errors)."""
    X = np.asarray(X, float).reshape(array.n_pillars, 2)
    syms = lattice_symmetries(array) if symmetries is None else symmetries
    return [g for g in syms if np.max(np.linalg.norm(X[g.perm] - X @ g.R.T, axis=1), initial=0.0) <= tol]


def canonical_partition(ids: np.ndarray) -> np.ndarray:
    """The partition of the pillars that the cluster ids ``ids`` (N,) define, as the smallest
    pillar index of each pillar's block (a negative id: a lone pillar, a block of its own).
    Two id arrays define the same partition iff their canonical arrays are equal, whatever the
    labels."""
    ids = np.asarray(ids).ravel()
    n = ids.size
    key = np.where(ids < 0, -1 - np.arange(n), ids)  # lone pillars: distinct labels of their own
    _, first, inv = np.unique(key, return_index=True, return_inverse=True)
    return first[inv.ravel()]


def map_ids(ids: np.ndarray, g: LatticeSymmetry) -> np.ndarray:
    """Cluster ids of the state mapped by ``g``: pillar ``perm[k]`` gets pillar ``k``'s id."""
    ids = np.asarray(ids).ravel()
    out = np.empty_like(ids)
    out[g.perm] = ids
    return out


def matching_symmetry(ids_a: np.ndarray, ids_b: np.ndarray,
                      symmetries: list[LatticeSymmetry] | None = None) -> LatticeSymmetry | None:
    """The first of ``symmetries`` (default: none but the identity, i.e. the partitions as they
    are) that maps the partition of ``ids_a`` onto that of ``ids_b``; None if none does."""
    ids_a, ids_b = np.asarray(ids_a).ravel(), np.asarray(ids_b).ravel()
    if ids_a.shape != ids_b.shape:
        raise ValueError(f"assignments of different arrays ({ids_a.size} and {ids_b.size} pillars)")
    target = canonical_partition(ids_b)
    if symmetries is None:
        n = ids_a.size
        symmetries = [LatticeSymmetry("identity", np.eye(2), np.arange(n))]
    for g in symmetries:
        if np.array_equal(canonical_partition(map_ids(ids_a, g)), target):
            return g
    return None


def same_partition(ids_a: np.ndarray, ids_b: np.ndarray,
                   symmetries: list[LatticeSymmetry] | None = None) -> bool:
    """Whether the two assignments are the same partition, modulo ``symmetries``
    (:func:`matching_symmetry`)."""
    return matching_symmetry(ids_a, ids_b, symmetries) is not None
