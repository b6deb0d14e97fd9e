"""Meshing of the multiply connected liquid-surface domain of a pillar array.

Geometry and scaling (shared with :mod:`elastocap.pillars.interface`)
-------------------------------------------------------------
All lengths are scaled by the pillar spacing ``D``.  An array of ``nx x ny`` pillars has
its bases on the unit lattice ``(i + 1/2, j + 1/2)``, ``i < nx``, ``j < ny``; the
computational rectangle is ``[0, nx] x [0, ny]``, so the outer walls (symmetry planes of
the paper, Sec. III.C) lie half a spacing outside the outer bases.  Pillar ``k`` has
its tip disc, of radius ``rho = R / D``, centred at ``base_k + X_k`` where ``X_k`` is the
horizontal tip displacement.  Pillars are numbered row by row: ``k = j * nx + i``.

The liquid surface is a graph over the rectangle minus the tip discs.  The discs are
replaced by polygons with ``n_tip`` vertices *on* the circle; for quadratic elements the
boundary edge midpoints are moved onto the circle as well (an isoparametric ``MeshTri2``),
so the geometry error is ``O(h^2)`` for P1 and ``O(h^4)`` (area) for P2.

Boundary tags: ``'walls'`` (all four outer walls), ``'left'``, ``'right'``,
``'bottom'``, ``'top'``, and ``'tip0'``, ``'tip1'``, ... one per pillar.

Mesher choice: Shewchuk's Triangle (``triangle`` bindings), constrained quality Delaunay
with prescribed boundary vertices (switch ``Y``: no Steiner points on the boundary, so
the tip circles keep exactly the vertices placed on them and the mesh can be moved
smoothly with a tip -- see :func:`moved_mesh`).  The grading from the fine tip circles to
the coarser bulk comes from Triangle's quality refinement (minimum angle) plus a bulk
area bound.  ``benchmarks/bench_interface.py`` times it.

Graded tip layers (the default, ``settings.tip_layer``): the surface turns steep at the
tip edges in a layer of width ``rho (1 - sin^2 phi) / 2`` (:func:`layer_width`), so every
tip gets a structured stack of rings (:func:`tip_rings`, :func:`ring_radii`): the first
a fraction ``layer_first`` of that width thick, each next one ``layer_growth`` times
thicker until the cells are isotropic, ``ring_segments`` segments per ring, capped at a
third of the tip's free room.  Triangle meshes the rest, its boundary being the
outermost rings and the walls.  For P2 every edge between two ring vertices of a tip gets
its midpoint at the polar mean of its ends (:func:`_curve_rings`): the element maps follow
the polar map, so the thin curved cells stay valid however thin.  The mesh carries
``tip_rings`` (radii per tip) and ``layer_sine`` (the design sine per tip).

The module is pure: numpy, scipy, skfem and triangle only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import skfem
import triangle as tr
from scipy.spatial import cKDTree

from elastocap.errors import PhysicalLimitError
from . import _interface_kernels as _kern

__all__ = [
    "PillarArray",
    "pillar_bases",
    "tip_segments",
    "check_tip_positions",
    "make_mesh",
    "moved_mesh",
    "make_annulus_mesh",
    "tip_cutoff",
    "cutoff_radii",
    "tip_room",
    "layer_width",
    "tip_rings",
    "locate_points",
    "max_edge_length",
    "nearest_tip",
]


@dataclass(frozen=True)
class PillarArray:
    """A square array of pillars, dimensionless (lengths by the spacing ``D``).

    Attributes
    ----------
    nx, ny:
        Number of pillars along x and y.
    tip_radius:
        ``rho = R / D`` (paper: 150 nm / 2 um = 0.075).
    pillar_length:
        ``ell = L / D`` (paper: 4.5 um / 2 um = 2.25).
    """

    nx: int = 2
    ny: int = 2
    tip_radius: float = 0.075
    pillar_length: float = 2.25

    def __post_init__(self):
        if int(self.nx) < 1 or int(self.ny) < 1:
            raise ValueError("nx and ny must be >= 1")
        if not 0.0 < self.tip_radius < 0.5:
            raise ValueError("tip_radius must lie in (0, 0.5) spacings")
        if not self.pillar_length > 0.0:
            raise ValueError("pillar_length must be positive")

    @property
    def n_pillars(self) -> int:
        return int(self.nx) * int(self.ny)

    @property
    def box_area(self) -> float:
        return float(self.nx * self.ny)

    @property
    def domain_area(self) -> float:
        """Exact area of the rectangle minus the (non-overlapping) tip discs."""
        return self.box_area - self.n_pillars * np.pi * self.tip_radius ** 2


def pillar_bases(array: PillarArray) -> np.ndarray:
    """Base positions, shape ``(n_pillars, 2)``, numbered ``k = j * nx + i``."""
    i, j = np.meshgrid(np.arange(array.nx), np.arange(array.ny), indexing="xy")
    return np.column_stack([i.ravel() + 0.5, j.ravel() + 0.5]).astype(float)


def tip_segments(array: PillarArray, settings) -> int:
    """Number of polygon vertices on each tip circle for the given settings."""
    h_tip = settings.mesh_size * settings.tip_size_ratio
    n = int(np.ceil(2.0 * np.pi * array.tip_radius / h_tip))
    n = max(n, int(settings.min_tip_segments))
    return n + (n % 2)  # even, so opposite points exist (symmetry of the polygon)


def check_tip_positions(array: PillarArray, tip_positions, min_gap: float = 0.0):
    """Validate tip displacements; return the tip centres, shape ``(n, 2)``.

    Raises :class:`PhysicalLimitError` if two discs overlap (gap <= ``min_gap``) or a disc
    crosses a wall (it would overlap its mirror image).
    """
    X = np.asarray(tip_positions, dtype=float).reshape(-1, 2)
    if X.shape[0] != array.n_pillars:
        raise ValueError(f"expected {array.n_pillars} tip displacements, got {X.shape[0]}")
    c = pillar_bases(array) + X
    rho = array.tip_radius
    wall_gap = np.min(np.column_stack([c[:, 0], array.nx - c[:, 0],
                                       c[:, 1], array.ny - c[:, 1]]), axis=1) - rho
    if np.any(wall_gap <= 0.5 * min_gap):
        k = int(np.argmin(wall_gap))
        raise PhysicalLimitError(f"tip {k} touches or crosses a symmetry wall "
                                 f"(gap {wall_gap[k]:.3g})")
    if len(c) > 1:
        d, _ = cKDTree(c).query(c, k=2)
        gap = d[:, 1] - 2 * rho
        if np.any(gap <= min_gap):
            k = int(np.argmin(gap))
            raise PhysicalLimitError(f"tip {k} overlaps a neighbouring tip (gap {gap[k]:.3g})")
    return c


#: growth of the boundary spacing with the distance from the nearest tip edge
_GRADING = 0.5

#: The smooth cutoff ``chi_k`` of tip ``k`` (:func:`tip_cutoff`) is 1 up to the radius
#: ``rho + CUTOFF_INNER (room - rho)`` and 0 beyond ``rho + CUTOFF_OUTER (room - rho)``,
#: ``room`` the distance to the Voronoi boundary of the tip or to a wall
#: (:func:`tip_room`).  The mesh motion of :func:`moved_mesh` and the domain-integral
#: forces of :mod:`elastocap.pillars.interface` both use these radii (via
#: :func:`cutoff_radii`): the forces equal ``-dA/dX`` of the discrete area exactly only
#: if they differentiate the same motion.
CUTOFF_INNER = 0.1
CUTOFF_OUTER = 0.9


def tip_room(array, centres: np.ndarray) -> np.ndarray:
    """Per tip, the distance from its centre to the bisector with the nearest other tip
    or to the nearest wall, shape ``(n,)`` (``array`` may lack ``nx``/``ny``: no walls)."""
    c = np.asarray(centres, dtype=float).reshape(-1, 2)
    n = len(c)
    if n > 1:
        dd, _ = cKDTree(c).query(c, k=2)
        d_tip = dd[:, 1]
    else:
        d_tip = np.full(n, np.inf)
    nx = getattr(array, "nx", np.inf)
    ny = getattr(array, "ny", np.inf)
    return np.minimum.reduce([0.5 * d_tip, c[:, 0], nx - c[:, 0], c[:, 1], ny - c[:, 1]])


def cutoff_radii(array, centres: np.ndarray):
    """``(inner, outer)`` radii of the cutoffs ``chi_k``, each of shape ``(n,)``."""
    rho = array.tip_radius
    room = tip_room(array, centres)
    return rho + CUTOFF_INNER * (room - rho), rho + CUTOFF_OUTER * (room - rho)


def layer_width(tip_radius: float, contact_sine) -> np.ndarray:
    """Width of the steep layer of the surface at a tip edge, ``rho (1 - s^2) / 2``.

    Near a tip edge where the surface is steep the shape is catenoid-like: a graph
    ``S(r)`` with ``dS/dr = a / sqrt(r^2 - a^2)``, ``a = s rho`` (``s = sin phi`` the contact
    sine), whose gradient varies on the length ``(rho^2 - a^2) / (2 rho)``.  The graded
    ring layer of :func:`make_mesh` starts with cells a fraction of this."""
    s = np.clip(np.abs(np.asarray(contact_sine, dtype=float)), 0.0, 1.0)
    return 0.5 * tip_radius * (1.0 - s * s)


def ring_radii(tip_radius: float, n_theta: int, width: float, first: float, growth: float,
               cap: float) -> np.ndarray:
    """Radii ``rho = r_0 < r_1 < ...`` of the graded ring layer around one tip.

    Thickness ``first * width`` next to the tip edge, growing by ``growth`` per ring, until
    a ring is as thick as its angular spacing ``2 pi r / n_theta`` (cells isotropic: the
    unstructured mesh takes over) or the layer would pass ``rho + cap``."""
    rho = float(tip_radius)
    r = [rho]
    t = max(float(first) * float(width), 1e-9 * rho)
    while r[-1] + t <= rho + cap:
        r.append(r[-1] + t)
        if t >= 2.0 * np.pi * r[-1] / n_theta:
            break
        t *= growth
    return np.array(r)


def _graded_line(p0, p1, size, include_end=False):
    """Points from ``p0`` towards ``p1`` with local spacing ``size(x)`` (a callable on
    (2, m) arrays), rescaled to end exactly at ``p1``."""
    p0 = np.asarray(p0, dtype=float)
    p1 = np.asarray(p1, dtype=float)
    L = float(np.linalg.norm(p1 - p0))
    ts = [0.0]
    while ts[-1] < L:
        x = p0 + (p1 - p0) * (ts[-1] / L)
        ts.append(ts[-1] + float(size(x[:, None])[0]))
    ts = np.array(ts)
    if len(ts) > 2 and (ts[-1] - L) > 0.5 * (ts[-1] - ts[-2]):
        ts = ts[:-1]  # drop the overshoot, stretch the rest
    ts = ts * (L / ts[-1])
    if not include_end:
        ts = ts[:-1]
    return p0[None, :] + (ts[:, None] / L) * (p1 - p0)[None, :]


def _size_function(centres, rho, h_tip, h):
    tree = cKDTree(centres) if len(centres) else None

    def size(x):
        if tree is None:
            return np.full(x.shape[1], h)
        d, _ = tree.query(x.T)
        return np.clip(h_tip + _GRADING * (d - rho), h_tip, h)
    return size


def _pslg(array: PillarArray, centres: np.ndarray, n_tip: int, h_wall: float):
    nx, ny = float(array.nx), float(array.ny)
    # walls: counter-clockwise, spacing graded from the tip size near tips to h_wall
    h_tip = 2.0 * np.pi * array.tip_radius / n_tip
    size = _size_function(centres, array.tip_radius, h_tip, h_wall)
    corners = [(0.0, 0.0), (nx, 0.0), (nx, ny), (0.0, ny)]
    wall = np.vstack([_graded_line(corners[i], corners[(i + 1) % 4], size) for i in range(4)])
    nw = len(wall)
    seg_w = np.column_stack([np.arange(nw), (np.arange(nw) + 1) % nw])
    th = 2.0 * np.pi * np.arange(n_tip) / n_tip
    circ = array.tip_radius * np.column_stack([np.cos(th), np.sin(th)])
    pts = [wall]
    segs = [seg_w]
    marks = [np.ones(nw, dtype=np.int32)]
    for k, c in enumerate(centres):
        off = nw + k * n_tip
        pts.append(c + circ)
        loc = np.arange(n_tip)
        segs.append(np.column_stack([off + loc, off + (loc + 1) % n_tip]))
        marks.append(np.full(n_tip, 2 + k, dtype=np.int32))
    return (np.vstack(pts), np.vstack(segs), np.concatenate(marks), nw)


def _symmetric_cell(array: PillarArray, n_tip: int, h: float, settings):
    """Mesh of one unit cell centred at the origin with the full square symmetry: the
    wedge ``0 <= y <= x <= 1/2`` minus the disc is meshed once and reflected."""
    rho = array.tip_radius
    m = n_tip // 8
    th = np.linspace(0.0, np.pi / 4, m + 1)
    arc = rho * np.column_stack([np.cos(th), np.sin(th)])          # (rho,0) -> diag
    h_tip = 2.0 * np.pi * rho / n_tip
    size = _size_function(np.zeros((1, 2)), rho, h_tip, h)
    bottom = _graded_line((rho, 0.0), (0.5, 0.0), size, include_end=True)
    right = _graded_line((0.5, 0.0), (0.5, 0.5), size, include_end=True)
    diag = _graded_line((rho / np.sqrt(2), rho / np.sqrt(2)), (0.5, 0.5), size,
                        include_end=True)[::-1]
    # loop: bottom (rho,0)->(.5,0), right (.5,0)->(.5,.5), diag (.5,.5)->arc end, arc back
    loop = np.vstack([bottom[:-1], right[:-1], diag[:-1], arc[::-1][:-1]])
    nl = len(loop)
    segs = np.column_stack([np.arange(nl), (np.arange(nl) + 1) % nl])
    max_area = np.sqrt(3.0) / 4.0 * h * h
    out = tr.triangulate({"vertices": loop, "segments": segs},
                         f"pq{float(settings.min_angle):g}a{max_area:.15f}YQ")
    p, t = out["vertices"], out["triangles"]
    # reflect across y = x, then x = 0, then y = 0 (duplicates merged by the caller)
    for refl in (lambda q: q[:, ::-1], lambda q: q * np.array([-1.0, 1.0]),
                 lambda q: q * np.array([1.0, -1.0])):
        p, t = np.vstack([p, refl(p)]), np.vstack([t, t + len(p)])
    return _merge(p, t)


def ring_segments(settings) -> int:
    """Segments on each tip circle of a graded (ring-layer) mesh: ``settings.ring_segments``
    rounded up to a multiple of 8 (the polygon then has the symmetry of the square)."""
    return 8 * int(np.ceil(int(settings.ring_segments) / 8))


def tip_rings(array: PillarArray, centres: np.ndarray, settings, contact_sine=None):
    """Radii of the graded ring layer of every tip, a list of arrays (see :func:`ring_radii`).

    The first ring's thickness is ``settings.layer_first`` times the steep-layer width
    :func:`layer_width` at the design contact sine ``contact_sine`` (a number or one per
    tip; ``None``: ``settings.layer_sine``), capped at ``settings.layer_max_sine`` so that
    the width stays positive.  A layer stays within a third of the free room of its tip
    (:func:`tip_room`), so layers of close tips never meet."""
    n = len(centres)
    s = settings.layer_sine if contact_sine is None else contact_sine
    s = np.minimum(np.broadcast_to(np.abs(np.asarray(s, dtype=float)), (n,)),
                   float(settings.max_contact_sine))
    width = layer_width(array.tip_radius, s)
    room = tip_room(array, centres) - array.tip_radius
    nt = ring_segments(settings)
    return [ring_radii(array.tip_radius, nt, width[k], settings.layer_first,
                       settings.layer_growth, room[k] / 3.0) for k in range(n)]


def _ring_cells(radii: np.ndarray, th: np.ndarray, closed: bool):
    """Structured triangles between consecutive rings: vertices ``(j, i)`` numbered
    ``j * m + i`` (``m = len(th)``), quads split along alternating diagonals (mirror
    symmetric about ``th = 0``)."""
    m = len(th)
    nq = m if closed else m - 1
    j, i = np.meshgrid(np.arange(len(radii) - 1), np.arange(nq), indexing="ij")
    j, i = j.ravel(), i.ravel()
    i1 = (i + 1) % m
    a, b = j * m + i, j * m + i1
    c, d = (j + 1) * m + i1, (j + 1) * m + i
    even = (i % 2) == 0
    t1 = np.where(even[:, None], np.column_stack([a, b, c]), np.column_stack([a, b, d]))
    t2 = np.where(even[:, None], np.column_stack([a, c, d]), np.column_stack([b, c, d]))
    return np.vstack([t1, t2])


def _layered(array: PillarArray, centres: np.ndarray, settings, rings):
    """Ring layers around the tips, Triangle outside the outermost rings."""
    nt = ring_segments(settings)
    h = float(settings.mesh_size)
    th = 2.0 * np.pi * np.arange(nt) / nt
    unit = np.column_stack([np.cos(th), np.sin(th)])
    nx, ny = float(array.nx), float(array.ny)
    R = np.array([r[-1] for r in rings])
    tree = cKDTree(centres)

    def size(x):
        d, k = tree.query(x.T)
        h0 = 2.0 * np.pi * R[k] / nt
        return np.clip(h0 + _GRADING * (d - R[k]), h0, max(h, h0))
    corners = [(0.0, 0.0), (nx, 0.0), (nx, ny), (0.0, ny)]
    wall = np.vstack([_graded_line(corners[i], corners[(i + 1) % 4], size) for i in range(4)])
    nw = len(wall)
    pts, segs = [wall], [np.column_stack([np.arange(nw), (np.arange(nw) + 1) % nw])]
    loc = np.arange(nt)
    for k, c in enumerate(centres):
        off = nw + k * nt
        pts.append(c + R[k] * unit)
        segs.append(np.column_stack([off + loc, off + (loc + 1) % nt]))
    pts = np.vstack(pts)
    max_area = np.sqrt(3.0) / 4.0 * h * h
    out = tr.triangulate({"vertices": pts, "segments": np.vstack(segs), "holes": centres},
                         f"pq{float(settings.min_angle):g}a{max_area:.15f}YQ")
    if "triangles" not in out:
        raise PhysicalLimitError("triangulation failed (empty mesh) outside the tip layers")
    P = [out["vertices"]]
    if not np.allclose(P[0][:len(pts)], pts, rtol=0.0, atol=1e-12):
        raise RuntimeError("Triangle renumbered the input vertices")
    T = [out["triangles"]]
    n0 = len(P[0])
    for k, c in enumerate(centres):
        r = rings[k]
        J = len(r) - 1
        if J == 0:
            continue
        local = (c[None, None, :] + r[:-1, None, None] * unit[None, :, :]).reshape(-1, 2)
        # global index of ring vertex (j, i): new points for j < J, Triangle's for j = J
        gidx = np.concatenate([n0 + np.arange(J * nt), nw + k * nt + loc])
        T.append(gidx[_ring_cells(r, th, True)])
        P.append(local)
        n0 += len(local)
    return np.vstack(P), np.vstack(T)


def _symmetric_layered_cell(array: PillarArray, settings, radii):
    """One lattice cell (centre 0) with the ring layer, full square symmetry: the wedge
    ``0 <= y <= x <= 1/2`` is meshed once (rings + Triangle) and reflected."""
    nt = ring_segments(settings)
    m = nt // 8
    h = float(settings.mesh_size)
    th = np.linspace(0.0, np.pi / 4, m + 1)
    R = radii[-1]
    h0 = 2.0 * np.pi * R / nt

    def size(x):
        d = np.linalg.norm(x, axis=0)
        return np.clip(h0 + _GRADING * (d - R), h0, max(h, h0))
    arc = R * np.column_stack([np.cos(th), np.sin(th)])
    bottom = _graded_line((R, 0.0), (0.5, 0.0), size, include_end=True)
    right = _graded_line((0.5, 0.0), (0.5, 0.5), size, include_end=True)
    diag = _graded_line(arc[-1], (0.5, 0.5), size, include_end=True)[::-1]
    loop = np.vstack([bottom[:-1], right[:-1], diag[:-1], arc[::-1][:-1]])
    nl = len(loop)
    segs = np.column_stack([np.arange(nl), (np.arange(nl) + 1) % nl])
    max_area = np.sqrt(3.0) / 4.0 * h * h
    out = tr.triangulate({"vertices": loop, "segments": segs},
                         f"pq{float(settings.min_angle):g}a{max_area:.15f}YQ")
    p, t = out["vertices"], out["triangles"]
    ring_p = (radii[:, None, None] * np.stack([np.cos(th), np.sin(th)], axis=-1)[None]).reshape(-1, 2)
    rt = _ring_cells(radii, th, False) + len(p)
    p, t = np.vstack([p, ring_p]), np.vstack([t, rt])
    p, t = _merge(p, t)
    for refl in (lambda q: q[:, ::-1], lambda q: q * np.array([-1.0, 1.0]),
                 lambda q: q * np.array([1.0, -1.0])):
        p, t = np.vstack([p, refl(p)]), np.vstack([t, t + len(p)])
    return _merge(p, t)


def _curve_rings(m: skfem.MeshTri1, array, centres: np.ndarray, rings, nt: int):
    """Isoparametric P2 mesh whose cells in the ring layers follow the polar map exactly
    at their edge midpoints: an edge joining two ring vertices of tip ``k`` (radii and
    angles ``(r1, t1)``, ``(r2, t2)``) gets its midpoint at radius ``(r1 + r2)/2`` and
    angle ``(t1 + t2)/2``.  On the tip circle this is the midpoint of the arc; inside
    the layer it keeps the element maps of the thin curved cells valid (a straight chord
    of a ring is farther from its arc than a first ring is thick)."""
    m2 = skfem.MeshTri2.from_mesh(m)
    doflocs = m2.doflocs.copy()
    nv = m.p.shape[1]
    x = m.p
    owner = np.full(nv, -1)
    rad = np.zeros(nv)
    ang = np.zeros(nv)
    if len(centres):
        d, k = cKDTree(centres).query(x.T)
        for kk in range(len(centres)):
            sel = np.nonzero(k == kk)[0]
            r = np.linalg.norm(x[:, sel] - centres[kk][:, None], axis=0)
            a = np.arctan2(x[1, sel] - centres[kk][1], x[0, sel] - centres[kk][0])
            rr = np.asarray(rings[kk])
            j = np.argmin(np.abs(r[:, None] - rr[None, :]), axis=1)
            on_ring = np.abs(r - rr[j]) < 1e-9 * max(1.0, rr[-1])
            on_ray = np.abs(np.remainder(a * nt / (2 * np.pi) + 0.5, 1.0) - 0.5) < 1e-6
            ok = on_ring & on_ray
            owner[sel[ok]] = kk
            rad[sel[ok]] = rr[j[ok]]
            ang[sel[ok]] = a[ok]
    f = m.facets
    both = (owner[f[0]] >= 0) & (owner[f[0]] == owner[f[1]])
    e = np.nonzero(both)[0]
    k = owner[f[0, e]]
    rm = 0.5 * (rad[f[0, e]] + rad[f[1, e]])
    da = np.remainder(ang[f[1, e]] - ang[f[0, e]] + np.pi, 2 * np.pi) - np.pi
    am = ang[f[0, e]] + 0.5 * da
    doflocs[:, nv + e] = centres[k].T + rm * np.vstack([np.cos(am), np.sin(am)])
    return _carry_cache(m, skfem.MeshTri2(doflocs, m2.t, _boundaries=dict(m.boundaries)))


def _merge(p: np.ndarray, t: np.ndarray, tol: float = 1e-10):
    key = np.round(p / tol).astype(np.int64)
    _, first, inv = np.unique(key, axis=0, return_index=True, return_inverse=True)
    return p[first], inv.reshape(-1)[t]


def _orient(p: np.ndarray, t: np.ndarray) -> np.ndarray:
    a, b, c = p[t[:, 0]], p[t[:, 1]], p[t[:, 2]]
    det = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    t = t.copy()
    neg = det < 0
    t[neg, 1], t[neg, 2] = t[neg, 2].copy(), t[neg, 1].copy()
    return t


def make_mesh(array: PillarArray, tip_positions, settings,
              symmetric: bool = False, contact_sine=None) -> skfem.MeshTri:
    """Triangulate ``[0,nx]x[0,ny]`` minus the tip discs.

    ``symmetric=True`` (only for vertical pillars, ``tip_positions == 0``) builds the mesh
    from one cell with the full symmetry of the square lattice (reflections in the
    cell mid-lines and diagonals), so that symmetric states give symmetric discrete
    solutions exactly (zero forces to solver tolerance, exactly degenerate modes).

    ``settings`` is an :class:`elastocap.pillars.interface.InterfaceSolverSettings` (duck typed:
    ``mesh_size``, ``tip_size_ratio``, ``min_tip_segments``, ``min_angle``,
    ``element_order``).  Returns a ``skfem.MeshTri1`` for order 1, an isoparametric
    ``skfem.MeshTri2`` (a subclass of ``MeshTri1``, tip-edge midpoints on the circles)
    for order 2, tagged with ``'walls'``, ``'left'``, ``'right'``, ``'bottom'``, ``'top'``,
    ``'tip0'``, ...
    """
    centres = check_tip_positions(array, tip_positions, 0.0)
    if getattr(settings, "tip_layer", False):
        return _make_layered_mesh(array, tip_positions, centres, settings, symmetric,
                                  contact_sine)
    n_tip = tip_segments(array, settings)
    h = float(settings.mesh_size)
    if symmetric:
        if np.any(np.asarray(tip_positions, dtype=float) != 0.0):
            raise ValueError("symmetric meshes need all tips at their bases")
        n_tip = 8 * int(np.ceil(n_tip / 8))
        cp, ct = _symmetric_cell(array, n_tip, h, settings)
        bases = pillar_bases(array)
        P = (cp[None, :, :] + bases[:, None, :]).reshape(-1, 2)
        T = (ct[None, :, :] + len(cp) * np.arange(len(bases))[:, None, None]).reshape(-1, 3)
        P, T = _merge(P, T)
        T = _orient(P, T)
        p, t = np.ascontiguousarray(P.T), np.ascontiguousarray(T.T)
    else:
        pts, segs, marks, nw = _pslg(array, centres, n_tip, h)
        max_area = np.sqrt(3.0) / 4.0 * h * h
        opts = f"pq{float(settings.min_angle):g}a{max_area:.15f}YQ"
        out = tr.triangulate({"vertices": pts, "segments": segs, "segment_markers": marks,
                              "holes": centres}, opts)
        if "triangles" not in out:
            raise PhysicalLimitError(f"triangulation failed (empty mesh) with {n_tip} segments per "
                                     f"tip circle and mesh_size {h:g}")
        p = np.ascontiguousarray(out["vertices"].T)
        t = np.ascontiguousarray(out["triangles"].T)
    if t.shape[1] == 0:
        raise PhysicalLimitError("triangulation failed (empty mesh)")
    m = skfem.MeshTri1(p, t)
    m = _tag(m, array, centres)
    if int(settings.element_order) == 2:
        m = _to_quadratic(m, array, centres)
    return m


def _make_layered_mesh(array, tip_positions, centres, settings, symmetric, contact_sine):
    rings = tip_rings(array, centres, settings, contact_sine)
    nt = ring_segments(settings)
    if symmetric:
        if np.any(np.asarray(tip_positions, dtype=float) != 0.0):
            raise ValueError("symmetric meshes need all tips at their bases")
        rings = [rings[0]] * len(centres)  # vertical tips: the same room and design sine
        cp, ct = _symmetric_layered_cell(array, settings, rings[0])
        bases = pillar_bases(array)
        P = (cp[None, :, :] + bases[:, None, :]).reshape(-1, 2)
        T = (ct[None, :, :] + len(cp) * np.arange(len(bases))[:, None, None]).reshape(-1, 3)
        P, T = _merge(P, T)
    else:
        P, T = _layered(array, centres, settings, rings)
    T = _orient(P, T)
    m = skfem.MeshTri1(np.ascontiguousarray(P.T), np.ascontiguousarray(T.T))
    m = _tag(m, array, centres)
    design = np.clip(np.broadcast_to(np.abs(np.asarray(
        settings.layer_sine if contact_sine is None else contact_sine, dtype=float)),
        (len(centres),)), 0.0, float(settings.max_contact_sine))
    if int(settings.element_order) == 2:
        m = _curve_rings(m, array, centres, rings, nt)
    m.tip_rings = rings  # the radii of every tip's ring layer
    m.layer_sine = design  # the contact sine per tip the layers were designed for
    return m


def _carry_cache(src, dst):
    """Copy skfem's cached facet tables between meshes with the same ``t`` (skfem's
    ``with_boundaries``/constructors would rebuild them: ~0.1 s per copy on 14x14)."""
    if src.t.shape == dst.t.shape and np.array_equal(src.t, dst.t):
        for name in ("_facets", "_t2f", "_f2t"):
            if hasattr(src, name):
                setattr(dst, name, getattr(src, name))
    return dst


def _tag(m: skfem.MeshTri1, array: PillarArray, centres: np.ndarray):
    bf = m.boundary_facets()
    mid = 0.5 * (m.p[:, m.facets[0, bf]] + m.p[:, m.facets[1, bf]])
    tol = 1e-9 * max(array.nx, array.ny)
    left = np.abs(mid[0]) < tol
    right = np.abs(mid[0] - array.nx) < tol
    bottom = np.abs(mid[1]) < tol
    top = np.abs(mid[1] - array.ny) < tol
    wall = left | right | bottom | top
    _, owner = cKDTree(centres).query(mid.T)
    bnd = {"walls": bf[wall], "left": bf[left], "right": bf[right],
           "bottom": bf[bottom], "top": bf[top]}
    tip = ~wall
    order = np.argsort(owner[tip], kind="stable")
    split = np.searchsorted(owner[tip][order], np.arange(len(centres) + 1))
    tipf = bf[tip][order]
    for k in range(len(centres)):
        bnd[f"tip{k}"] = tipf[split[k]:split[k + 1]]
    return _carry_cache(m, skfem.MeshTri1(m.p, m.t, _boundaries=bnd))


def _to_quadratic(m: skfem.MeshTri1, array: PillarArray, centres: np.ndarray):
    m2 = skfem.MeshTri2.from_mesh(m)
    doflocs = m2.doflocs.copy()
    nv = m.p.shape[1]
    for k, c in enumerate(centres):
        f = m.boundaries[f"tip{k}"]
        d = nv + f  # P2 edge dofs follow the vertex dofs, numbered by facet
        r = doflocs[:, d] - c[:, None]
        doflocs[:, d] = c[:, None] + array.tip_radius * r / np.linalg.norm(r, axis=0)
    return _carry_cache(m, skfem.MeshTri2(doflocs, m2.t, _boundaries=dict(m.boundaries)))


def make_annulus_mesh(r_in: float, r_out: float, settings) -> skfem.MeshTri:
    """Verification geometry: the annulus ``r_in < r < r_out`` (centre 0), boundary tags
    ``'tip0'`` (inner circle) and ``'tip1'`` (outer circle), same mesh settings and the
    same curved P2 treatment as :func:`make_mesh`."""
    h = float(settings.mesh_size)
    n_in = max(int(np.ceil(2 * np.pi * r_in / (h * settings.tip_size_ratio))),
               int(settings.min_tip_segments))
    n_out = max(int(np.ceil(2 * np.pi * r_out / h)), int(settings.min_tip_segments))
    pts, segs = [], []
    off = 0
    for r, nseg in ((r_in, n_in), (r_out, n_out)):
        th = 2 * np.pi * np.arange(nseg) / nseg
        pts.append(r * np.column_stack([np.cos(th), np.sin(th)]))
        loc = np.arange(nseg)
        segs.append(np.column_stack([off + loc, off + (loc + 1) % nseg]))
        off += nseg
    max_area = np.sqrt(3.0) / 4.0 * h * h
    out = tr.triangulate({"vertices": np.vstack(pts), "segments": np.vstack(segs),
                          "holes": np.zeros((1, 2))},
                         f"pq{float(settings.min_angle):g}a{max_area:.15f}YQ")
    m = skfem.MeshTri1(np.ascontiguousarray(out["vertices"].T),
                       np.ascontiguousarray(out["triangles"].T))
    bf = m.boundary_facets()
    mid = 0.5 * (m.p[:, m.facets[0, bf]] + m.p[:, m.facets[1, bf]])
    inner = np.linalg.norm(mid, axis=0) < 0.5 * (r_in + r_out)
    m = m.with_boundaries({"tip0": bf[inner], "tip1": bf[~inner]})
    if int(settings.element_order) == 2:
        m2 = skfem.MeshTri2.from_mesh(m)
        doflocs = m2.doflocs.copy()
        nv = m.p.shape[1]
        for name, r in (("tip0", r_in), ("tip1", r_out)):
            d = nv + m.boundaries[name]
            doflocs[:, d] *= r / np.linalg.norm(doflocs[:, d], axis=0)
        m = skfem.MeshTri2(doflocs, m2.t).with_boundaries(dict(m.boundaries))
    return m


def nearest_tip(array, centres: np.ndarray, x: np.ndarray):
    """``(dist, k)``: for each point of ``x`` (2, m), a tip ``k`` and its distance, such that
    ``k`` is the nearest tip whenever the point lies in the support of any cutoff
    (:func:`tip_cutoff`; the supports lie in the Voronoi cells of the tips).

    With every tip within half a spacing of its base (max-norm) and ``array`` a lattice
    (``nx``, ``ny``) the candidates are the 3x3 lattice cells around the point (a support
    reaches less than half a spacing beyond its centre, so it cannot reach a point farther
    than one cell from its base): nine candidates per point (a compiled loop,
    :func:`elastocap.pillars._interface_kernels.lattice_nearest`: 0.01 s for 183k points on
    14x14, against 0.15 s for the nine vectorised numpy passes and more for a KD-tree
    query).  Otherwise the exact nearest tip from a KD-tree."""
    c = np.asarray(centres, dtype=float).reshape(-1, 2)
    nx, ny = getattr(array, "nx", None), getattr(array, "ny", None)
    if nx is None or ny is None or len(c) != int(nx) * int(ny):
        d, k = cKDTree(c).query(x.T)
        return d, k
    nx, ny = int(nx), int(ny)
    if np.any(np.abs(c - pillar_bases(array)) >= 0.5):
        d, k = cKDTree(c).query(x.T)
        return d, k
    return _kern.lattice_nearest(np.ascontiguousarray(x, dtype=float), np.ascontiguousarray(c),
                                 nx, ny)


def tip_cutoff(array: PillarArray, centres: np.ndarray, k: int, x: np.ndarray,
               inner: float | None = None, outer: float | None = None) -> np.ndarray:
    """Smooth cutoff ``chi_k(x)``: 1 within ``inner`` of the tip-``k`` centre, 0 beyond
    ``outer``, a C^1 (cubic smoothstep) ramp in between.

    The default radii (:func:`cutoff_radii`, fractions :data:`CUTOFF_INNER` and
    :data:`CUTOFF_OUTER` of the free room) keep the support inside the Voronoi cell of the
    tip and away from the walls, so moving tip ``k`` by ``delta * chi_k`` moves no other
    boundary.
    """
    c = np.asarray(centres, dtype=float)[k]
    if inner is None or outer is None:
        ri, ro = cutoff_radii(array, centres)
        inner = ri[k] if inner is None else inner
        outer = ro[k] if outer is None else outer
    r = np.linalg.norm(x - c[:, None], axis=0)
    s = np.clip((outer - r) / (outer - inner), 0.0, 1.0)
    return s * s * (3.0 - 2.0 * s)


def moved_mesh(mesh, array: PillarArray, centres: np.ndarray, k, delta=None) -> skfem.Mesh:
    """Same topology with tips translated through a smooth node motion.

    ``moved_mesh(mesh, array, centres, k, delta)`` moves tip ``k`` by the 2-vector
    ``delta``; ``moved_mesh(mesh, array, centres, D)`` with ``D`` of shape ``(n, 2)`` moves
    every tip ``i`` by ``D[i]``.  Nodes move by ``sum_i D[i] chi_i(x)`` (:func:`tip_cutoff`),
    so tip nodes translate rigidly and the walls do not move.  ``centres`` are the tip
    centres of ``mesh``.  Used for clean finite differences with respect to tip positions
    (the interface code differentiates exactly this motion) and for cheap re-meshing of
    small tip moves.
    """
    n = len(centres)
    if delta is None:
        D = np.asarray(k, dtype=float).reshape(n, 2)
    else:
        D = np.zeros((n, 2))
        D[int(k)] = np.asarray(delta, dtype=float).reshape(2)
    x = mesh.doflocs
    new = x.copy()
    if np.any(D != 0.0):
        # the supports of the chi_i are disjoint and lie in the Voronoi cells of the tips
        # (outer radius < room <= half the distance to the nearest tip), so only the nearest
        # tip's chi can be nonzero at a node: one pass over the nodes instead of one per tip,
        # the same arithmetic as tip_cutoff (the result is bit-identical to the sum over i)
        c = np.asarray(centres, dtype=float)
        inner, outer = cutoff_radii(array, c)
        r, k = nearest_tip(array, c, x)
        s = np.clip((outer[k] - r) / (outer[k] - inner[k]), 0.0, 1.0)
        chi = s * s * (3.0 - 2.0 * s)
        new += D[k].T * chi[None, :]
    out = _carry_cache(mesh, type(mesh)(new, mesh.t, _boundaries=mesh.boundaries))
    for name in ("tip_rings", "layer_sine"):  # the layer design moves with the tips
        if hasattr(mesh, name):
            setattr(out, name, getattr(mesh, name))
    return out


def locate_points(mesh_p: np.ndarray, mesh_t: np.ndarray, x: np.ndarray,
                  n_candidates: int = 6):
    """Find the (straight-sided) triangle containing each point and its barycentric
    coordinates.  Returns ``(cells, bary)`` with ``cells = -1`` where no triangle
    contains the point (e.g. inside a tip disc or in a sliver between chord and circle).
    """
    cent = mesh_p[:, mesh_t].mean(axis=1).T
    tree = cKDTree(cent)
    k = min(n_candidates, mesh_t.shape[1])
    _, cand = tree.query(x.T, k=k)
    cand = cand.reshape(x.shape[1], k)
    A = mesh_p[:, mesh_t[0]]
    B = mesh_p[:, mesh_t[1]]
    C = mesh_p[:, mesh_t[2]]
    cells = np.full(x.shape[1], -1, dtype=np.int64)
    bary = np.zeros((3, x.shape[1]))
    best = np.full(x.shape[1], -np.inf)
    for j in range(k):
        e = cand[:, j]
        a, b, c = A[:, e], B[:, e], C[:, e]
        v0, v1, v2 = b - a, c - a, x - a
        det = v0[0] * v1[1] - v0[1] * v1[0]
        l1 = (v2[0] * v1[1] - v2[1] * v1[0]) / det
        l2 = (v0[0] * v2[1] - v0[1] * v2[0]) / det
        l0 = 1.0 - l1 - l2
        m = np.minimum(np.minimum(l0, l1), l2)
        better = m > best
        best = np.where(better, m, best)
        cells = np.where(better, e, cells)
        bary = np.where(better[None, :], np.vstack([l0, l1, l2]), bary)
    miss = best < -1e-10
    if np.any(miss) and k < min(24, mesh_t.shape[1]):
        c2, b2 = locate_points(mesh_p, mesh_t, x[:, miss], n_candidates=24)
        cells[miss], bary[:, miss] = c2, b2
        best[miss] = np.where(c2 >= 0, 0.0, -1.0)
    cells = np.where(best >= -1e-10, cells, -1)
    return cells, bary


def max_edge_length(mesh) -> float:
    """Longest (straight) edge of a triangulation, in spacings.

    ``mesh_size`` is only an upper bound of it (see
    :class:`elastocap.pillars.interface.InterfaceSolverSettings`)."""
    p, f = mesh.p, mesh.facets
    return float(np.max(np.linalg.norm(p[:, f[0]] - p[:, f[1]], axis=0)))
