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
thicker until the cells are isotropic, ``ring_segments`` segments per ring.  The layer is
graded by the local room: along each ray it reaches at most a third of that ray's room (the
distance to the tip's Voronoi boundary or a wall, :func:`ray_room`, :func:`layer_caps`), so a
narrow gap to a neighbour squeezes the layer on that side only, and the rings keep the
steep-layer design on the open sides where the surface turns steep (before, one uniform cap,
a third of the narrowest room, left tips a tenth of a diameter apart with no layer at all).
Tips in near-contact get more segments (:func:`tip_ring_segments`: the bulge of a curved
edge stays a tenth of the gap).  Triangle meshes the rest, its boundary being the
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
    "ray_room",
    "layer_caps",
    "tip_ring_segments",
    "moved_mesh_fits",
    "MOVE_LIMIT",
    "ring_offsets",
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


#: largest edge of a tip's outermost ring polygon, as a multiple of the bulk mesh size, that
#: :func:`ring_segments` allows.  Triangle may not split the ring's edges (switch ``Y``), so a
#: bulk mesh much finer than them leaves a hole of large cells around every tip.  Measured
#: (``benchmarks/bench_pillars_onset.py``, 6x6 onset, tip radius 0.075 D, outer ring edge with
#: 8 segments ~0.17 D): 8 segments give force errors of 2.1e-3 at a bulk mesh of 0.1 D
#: (edge/h 1.7) and of 1.6 (wrong forces) at 0.07 D (2.4); 16 segments at 0.07 D: 4.7e-4
RING_EDGE_RATIO = 1.5


def ring_segments(settings, tip_radius=None) -> int:
    """Segments on each tip circle of a graded (ring-layer) mesh: ``settings.ring_segments``
    rounded up to a multiple of 8 (the polygon then has the symmetry of the square); with the
    ``tip_radius``, raised (in multiples of 8) until an edge of the outermost ring (at most
    the lattice reach ``rho + (1/2 - rho)/3`` of :func:`layer_caps`) is no longer than
    :data:`RING_EDGE_RATIO` bulk cells ``settings.mesh_size``."""
    n = 8 * int(np.ceil(int(settings.ring_segments) / 8))
    if tip_radius is not None:
        r_out = float(tip_radius) + (0.5 - float(tip_radius)) / 3.0
        need = 2.0 * np.pi * r_out / (RING_EDGE_RATIO * float(settings.mesh_size))
        n = max(n, 8 * int(np.ceil(need / 8.0)))
    return n


def ray_room(array, centres: np.ndarray, n_theta: int) -> np.ndarray:
    """Free room of every tip along each of its ring rays, shape ``(n, n_theta)``.

    Ray ``i`` of tip ``k`` leaves the tip edge at ``c_k + rho u_i``, ``u_i = (cos, sin)(2 pi
    i / n_theta)``; its room is the distance from the tip edge to the first of the
    bisectors with the other tips (the boundary of the tip's Voronoi cell: along ``c_k + t
    u`` the bisector with tip ``m`` lies at ``t = |d|^2 / (2 u.d)``, ``d = c_m - c_k``, where
    ``u.d > 0``) and the walls (``array`` may lack ``nx``/``ny``: no walls).  The minimum
    over the rays is :func:`tip_room` minus ``rho`` up to the angular sampling."""
    c = np.asarray(centres, dtype=float).reshape(-1, 2)
    n = len(c)
    th = 2.0 * np.pi * np.arange(n_theta) / n_theta
    u = np.stack([np.cos(th), np.sin(th)], axis=-1)                    # (nt, 2)
    t = np.full((n, n_theta), np.inf)
    if n > 1:
        k = min(n, 25)  # a tip farther than the 24 nearest cannot bound a ray first on a lattice
        _, nb = cKDTree(c).query(c, k=k)
        d = c[nb[:, 1:]] - c[:, None, :]                               # (n, k-1, 2)
        ud = np.einsum("nmj,ij->nmi", d, u)                            # (n, k-1, nt)
        dd = np.einsum("nmj,nmj->nm", d, d)[:, :, None]
        with np.errstate(divide="ignore", invalid="ignore"):
            tb = np.where(ud > 1e-14 * np.sqrt(dd), dd / (2.0 * ud), np.inf)
        t = np.minimum(t, tb.min(axis=1))
    nx = getattr(array, "nx", None)
    ny = getattr(array, "ny", None)
    if nx is not None and ny is not None:
        with np.errstate(divide="ignore"):
            for lo, hi, j in ((0.0, float(nx), 0), (0.0, float(ny), 1)):
                uj = u[:, j][None, :]
                cj = c[:, j][:, None]
                tw = np.where(uj > 1e-14, (hi - cj) / uj, np.where(uj < -1e-14, (lo - cj) / uj, np.inf))
                t = np.minimum(t, tw)
    return t - array.tip_radius


#: growth bound of the ring layer's reach along the tip circle (:func:`layer_caps`): the
#: reaches of two rays ``pi/8`` apart differ by at most this factor, so the cells between
#: neighbouring rays stay close to isotropic in the angle where the reach changes
RAY_GROWTH = 1.5


def layer_caps(array, centres: np.ndarray, n_theta: int) -> np.ndarray:
    """Reach of the ring layer of every tip along each ray, shape ``(n, n_theta)``: a third
    of the ray's room (:func:`ray_room`; layers of two tips never meet, and Triangle keeps a
    third of a gap), at most a third of the lattice room ``1/2 - rho`` (the reach of a
    vertical tip: a tip in an open direction gets no longer layer than on the lattice), and
    growing by at most :data:`RAY_GROWTH` per ``pi/8`` of angle along the circle (``cap_i =
    min_j cap_j RAY_GROWTH^{8 |theta_i - theta_j| / pi}``, circular angle distance)."""
    rho = array.tip_radius
    room = np.minimum(ray_room(array, centres, n_theta), 0.5 - rho) / 3.0
    i = np.arange(n_theta)
    d = np.abs(i[:, None] - i[None, :])
    d = np.minimum(d, n_theta - d)
    return (room[:, None, :] * RAY_GROWTH ** (16.0 * d / n_theta)[None, :, :]).min(axis=2)


#: largest sagitta of a tip polygon's edge (``rho (1 - cos(pi / n_theta))``, how far the curved
#: P2 edge bulges beyond its chord) as a fraction of the tip's gap to its nearest neighbour (or
#: mirror image in a wall), :func:`tip_ring_segments`.  Measured on the clustered 2x2 of
#: benchmarks/bench_interface.py (tips 8-15 % of a diameter apart, fast preset, bulk 0.3 D, at
#: V/V_flat 0.87-0.86, against default refined 2.5x): 8 segments (sagitta up to 38 % of a gap)
#: give domain-integral forces off by 74-88 % and p by 6-7e-3; 16 (9.6 %) by 1 % and 1e-3
SAGITTA_FRACTION = 0.1


def tip_ring_segments(array, centres: np.ndarray, settings) -> np.ndarray:
    """Segments on each tip circle of a non-symmetric graded mesh, shape ``(n,)``: the
    preset's :func:`ring_segments`, raised (in multiples of 8, to at most 8 times that) until the
    sagitta ``rho (1 - cos(pi / n))`` of an edge is at most :data:`SAGITTA_FRACTION` of the
    tip's gap ``2 (room - rho)`` (:func:`tip_room`): tips in near-contact get the angular
    resolution their narrow gap needs, the others keep the preset's."""
    base = ring_segments(settings, array.tip_radius)
    rho = array.tip_radius
    gap = 2.0 * (tip_room(array, centres) - rho)
    # 1 - cos(pi/n) <= f gap / rho  <=>  n >= pi / arccos(1 - f gap / rho)
    need = np.pi / np.arccos(np.clip(1.0 - SAGITTA_FRACTION * gap / rho, -1.0, 1.0 - 1e-15))
    n = np.maximum(base, 8 * np.ceil(need / 8.0))
    return np.minimum(n, 8 * base).astype(int)


def tip_rings(array: PillarArray, centres: np.ndarray, settings, contact_sine=None, n_theta=None):
    """Radii of the graded ring layer of every tip, a list of arrays (see :func:`ring_radii`),
    along its most open rays.

    The first ring's thickness is ``settings.layer_first`` times the steep-layer width
    :func:`layer_width` at the design contact sine ``contact_sine`` (a number or one per
    tip; ``None``: ``settings.layer_sine``), capped at ``settings.layer_max_sine`` so that
    the width stays positive.  The stack may reach the tip's largest ray reach
    (:func:`layer_caps`); along each ray it is fitted into that ray's own reach by
    :func:`ring_offsets` (the layer is graded by the local room), so layers of close tips
    never meet and a narrow gap on one side does not thin the layer on the open sides.
    ``n_theta``: segments per tip (default :func:`ring_segments` on every tip)."""
    n = len(centres)
    s = settings.layer_sine if contact_sine is None else contact_sine
    s = np.minimum(np.broadcast_to(np.abs(np.asarray(s, dtype=float)), (n,)),
                   float(settings.max_contact_sine))
    width = layer_width(array.tip_radius, s)
    nts = np.broadcast_to(ring_segments(settings, array.tip_radius) if n_theta is None else n_theta, (n,))
    reach = np.zeros(n)
    for nt in np.unique(nts):
        sel = nts == nt
        reach[sel] = layer_caps(array, centres, int(nt))[sel].max(axis=1)
    return [ring_radii(array.tip_radius, int(nts[k]), width[k], settings.layer_first,
                       settings.layer_growth, reach[k]) for k in range(n)]


def ring_offsets(radii: np.ndarray, cap: np.ndarray) -> np.ndarray:
    """The ring stack ``radii`` (``rho = r_0 < ... < r_J``, geometric thicknesses ``t0 q^j``)
    fitted into the room ``cap`` of each ray: radii of shape ``(J + 1, len(cap))``.

    A ray with ``cap >= r_J - rho`` keeps the stack.  Otherwise the first ring keeps its
    thickness ``t0`` and the growth factor of that ray is lowered to the ``q`` at which the
    ``J`` rings end at ``rho + cap`` (``t0 (q^J - 1)/(q - 1) = cap``, monotone in ``q``:
    bisection); when even ``J`` rings of ``t0`` do not fit (``J t0 > cap``) the ray gets ``J``
    equal rings of ``cap / J``.  Every ray keeps ``J`` rings (the layer stays structured)
    and its radii increase.  One tip of :func:`ring_offsets_many`."""
    return ring_offsets_many([radii], [cap])[0]


def ring_offsets_many(radii_list, cap_list) -> list:
    """:func:`ring_offsets` of every tip (``radii_list[k]``, ``cap_list[k]``), the bisections of
    all the tips' squeezed rays done together (one vectorised loop instead of one per tip: on
    clustered 6x6 states the per-tip loops were 8 % of the dynamics' time)."""
    outs, jobs = [], []  # jobs: (tip, ray columns, t0, q_hi, J, T)
    for k, (radii, cap) in enumerate(zip(radii_list, cap_list)):
        r = np.asarray(radii, dtype=float)
        cap = np.asarray(cap, dtype=float)
        J = len(r) - 1
        out = np.repeat(r[:, None], len(cap), axis=1)
        outs.append(out)
        if J == 0:
            continue
        rho = r[0]
        T = np.minimum(cap, r[-1] - rho)
        short = T < r[-1] - rho
        if not np.any(short):
            continue
        t0 = r[1] - r[0]
        q_hi = (r[2] - r[1]) / t0 if J >= 2 else 1.0
        cols = np.nonzero(short)[0]
        Ts = T[short]
        geo = Ts > J * t0 * (1.0 + 1e-12)
        out[:, cols] = rho + np.arange(J + 1)[:, None] * (Ts / J)[None, :]  # equal rings
        if np.any(geo) and q_hi > 1.0:
            jobs.append((k, cols[geo], t0, q_hi, J, Ts[geo]))
    if not jobs:
        return outs
    t0 = np.concatenate([np.full(len(j[1]), j[2]) for j in jobs])
    qh = np.concatenate([np.full(len(j[1]), j[3]) for j in jobs])
    JJ = np.concatenate([np.full(len(j[1]), j[4]) for j in jobs])
    Tg = np.concatenate([j[5] for j in jobs])
    Jmax = int(JJ.max())
    jj = np.arange(Jmax)[:, None]
    mask = jj < JJ[None, :]  # the first J_k powers of each ray
    lo = np.ones(len(Tg))
    hi = qh.copy()
    for _ in range(60):  # sum_{j<J} q^j = T/t0, increasing in q
        mid = 0.5 * (lo + hi)
        f = np.where(mask, mid[None, :] ** jj, 0.0).sum(axis=0) * t0
        big = f > Tg
        hi = np.where(big, mid, hi)
        lo = np.where(big, lo, mid)
    q = 0.5 * (lo + hi)
    at = 0
    for k, cols, t0k, _, J, Tk in jobs:
        qk = q[at:at + len(cols)]
        at += len(cols)
        steps = t0k * qk[None, :] ** np.arange(J)[:, None]
        og = np.vstack([np.zeros((1, len(qk))), np.cumsum(steps, axis=0)])
        og *= (Tk / og[-1])[None, :]  # end exactly at the cap
        outs[k][:, cols] = outs[k][0, cols][None, :] + og
    return outs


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


def _layered(array: PillarArray, centres: np.ndarray, settings, rings, nts):
    """Ring layers around the tips, Triangle outside the outermost rings.

    Tip ``k`` has ``nts[k]`` rays; ray ``i`` carries the radii ``ring_offsets(rings[k],
    layer_caps)[:, i]`` (the layer graded by the local room).  Returns ``(P, T, polar,
    local)``: ``polar = (owner, radius, angle, n_theta)`` of every vertex (owner -1 off the
    ring layers) for :func:`_curve_rings`, and ``local`` the per-tip radii ``(J + 1, nts[k])``."""
    h = float(settings.mesh_size)
    nx, ny = float(array.nx), float(array.ny)
    n = len(centres)
    caps = [None] * n
    for nt in np.unique(nts):
        c_nt = layer_caps(array, centres, int(nt))
        for k in np.nonzero(nts == nt)[0]:
            caps[k] = c_nt[k]
    local = ring_offsets_many(rings, caps)
    units = [np.column_stack([np.cos(2.0 * np.pi * np.arange(nt) / nt),
                              np.sin(2.0 * np.pi * np.arange(nt) / nt)]) for nt in nts]
    R = np.array([loc_r[-1].max() for loc_r in local])
    NT = np.asarray(nts, dtype=float)
    tree = cKDTree(centres)

    def size(x):
        d, k = tree.query(x.T)
        h0 = 2.0 * np.pi * R[k] / NT[k]
        return np.clip(h0 + _GRADING * (d - R[k]), h0, np.maximum(h, h0))
    corners = [(0.0, 0.0), (nx, 0.0), (nx, ny), (0.0, ny)]
    wall = np.vstack([_graded_line(corners[i], corners[(i + 1) % 4], size) for i in range(4)])
    nw = len(wall)
    pts, segs = [wall], [np.column_stack([np.arange(nw), (np.arange(nw) + 1) % nw])]
    start = nw + np.concatenate([[0], np.cumsum(nts)[:-1]]).astype(int)  # outer ring of tip k
    for k, c in enumerate(centres):
        loc = np.arange(nts[k])
        pts.append(c + local[k][-1][:, None] * units[k])
        segs.append(np.column_stack([start[k] + loc, start[k] + (loc + 1) % nts[k]]))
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
    own, rad, ang, nth = [np.full(n0, -1)], [np.zeros(n0)], [np.zeros(n0)], [np.zeros(n0, dtype=int)]
    for k in range(n):  # the outer ring's vertices are Triangle's input vertices
        idx = start[k] + np.arange(nts[k])
        own[0][idx], rad[0][idx], nth[0][idx] = k, local[k][-1], nts[k]
        ang[0][idx] = np.arctan2(units[k][:, 1], units[k][:, 0])
    for k, c in enumerate(centres):
        r = local[k]
        J, nt = len(r) - 1, int(nts[k])
        if J == 0:
            continue
        th = 2.0 * np.pi * np.arange(nt) / nt
        pk = (c[None, None, :] + r[:-1, :, None] * units[k][None, :, :]).reshape(-1, 2)
        # global index of ring vertex (j, i): new points for j < J, Triangle's for j = J
        gidx = np.concatenate([n0 + np.arange(J * nt), start[k] + np.arange(nt)])
        T.append(gidx[_ring_cells(rings[k], th, True)])
        P.append(pk)
        own.append(np.full(len(pk), k))
        rad.append(r[:-1].ravel())
        ang.append(np.tile(np.arctan2(units[k][:, 1], units[k][:, 0]), J))
        nth.append(np.full(len(pk), nt))
        n0 += len(pk)
    polar = tuple(np.concatenate(q) for q in (own, rad, ang, nth))
    return np.vstack(P), np.vstack(T), polar, local


def _symmetric_layered_cell(array: PillarArray, settings, radii):
    """One lattice cell (centre 0) with the ring layer, full square symmetry: the wedge
    ``0 <= y <= x <= 1/2`` is meshed once (rings + Triangle) and reflected."""
    nt = ring_segments(settings, array.tip_radius)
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


def _curve_rings(m: skfem.MeshTri1, array, centres: np.ndarray, rings, nt: int, polar=None):
    """Isoparametric P2 mesh whose cells in the ring layers follow the polar map exactly
    at their edge midpoints: an edge joining two ring vertices of tip ``k`` (radii and
    angles ``(r1, t1)``, ``(r2, t2)``) gets its midpoint at radius ``(r1 + r2)/2`` and
    angle ``(t1 + t2)/2``.  On the tip circle this is the midpoint of the arc; inside
    the layer it keeps the element maps of the thin curved cells valid (a straight chord
    of a ring is farther from its arc than a first ring is thick).  ``polar``: ``(owner,
    radius, angle)`` of every vertex when the builder knows them (radii that vary from ray
    to ray), else found from ``rings``."""
    m2 = skfem.MeshTri2.from_mesh(m)
    doflocs = m2.doflocs.copy()
    nv = m.p.shape[1]
    x = m.p
    owner = np.full(nv, -1)
    rad = np.zeros(nv)
    ang = np.zeros(nv)
    nth = np.full(nv, nt)
    if polar is not None:
        owner, rad, ang, nth = (np.asarray(q).copy() for q in polar)
    elif len(centres):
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
    da = np.remainder(ang[f[1]] - ang[f[0]] + np.pi, 2 * np.pi) - np.pi
    # only edges of the structured layer (along a ray or between neighbouring rays): an edge
    # Triangle drew between two outer-ring vertices farther apart stays straight
    both &= np.abs(da) <= (2.0 * np.pi / np.maximum(nth[f[0]], 1)) * (1.0 + 1e-9)
    e = np.nonzero(both)[0]
    da = da[e]
    k = owner[f[0, e]]
    rm = 0.5 * (rad[f[0, e]] + rad[f[1, e]])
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
    nt = ring_segments(settings, array.tip_radius)
    nts = np.full(len(centres), nt) if symmetric else tip_ring_segments(array, centres, settings)
    rings = tip_rings(array, centres, settings, contact_sine, n_theta=nts)
    if symmetric:
        if np.any(np.asarray(tip_positions, dtype=float) != 0.0):
            raise ValueError("symmetric meshes need all tips at their bases")
        rings = [rings[0]] * len(centres)  # vertical tips: the same room and design sine
        cp, ct = _symmetric_layered_cell(array, settings, rings[0])
        bases = pillar_bases(array)
        P = (cp[None, :, :] + bases[:, None, :]).reshape(-1, 2)
        T = (ct[None, :, :] + len(cp) * np.arange(len(bases))[:, None, None]).reshape(-1, 3)
        P, T = _merge(P, T)
        polar, local = None, [np.repeat(r[:, None], nt, axis=1) for r in rings]
    else:
        P, T, polar, local = _layered(array, centres, settings, rings, nts)
    T = _orient(P, T)
    m = skfem.MeshTri1(np.ascontiguousarray(P.T), np.ascontiguousarray(T.T))
    m = _tag(m, array, centres)
    design = np.clip(np.broadcast_to(np.abs(np.asarray(
        settings.layer_sine if contact_sine is None else contact_sine, dtype=float)),
        (len(centres),)), 0.0, float(settings.max_contact_sine))
    if int(settings.element_order) == 2:
        m = _curve_rings(m, array, centres, rings, nt, polar)
    m.tip_rings = rings  # the radii of every tip's ring layer along its most open rays
    m.ring_radii = local  # per tip, the radii (J + 1, nt_k) on each ray (graded by the ray's room)
    m.ring_segments = np.asarray(nts)  # segments per tip circle
    m.layer_sine = design  # the contact sine per tip the layers were designed for
    m.built_centres = np.asarray(centres, dtype=float).copy()  # tip centres the mesh was built at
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
    for name in ("tip_rings", "ring_radii", "ring_segments", "layer_sine", "built_centres"):  # the layer design moves with the tips
        if hasattr(mesh, name):
            setattr(out, name, getattr(mesh, name))
    return out


#: largest displacement of a tip since its mesh was built (:func:`make_mesh`), as a fraction of
#: the tip's room (:func:`tip_room` minus the radius, the smaller of the room at the build and
#: now), for which a mesh moved with the tips (:func:`moved_mesh`) is still used
#: (:func:`moved_mesh_fits`).  Measured on the 2x2 of issue 13 (``fast``, bulk 0.3 D, V/V_flat
#: 0.93 and 0.90; docs/pillars-dynamics.md, "warm-solve force error"): a mesh built 0.05-0.6 of the
#: room away and moved to the tips gives forces within the fresh mesh's own error at room 0.16,
#: 1-2x it at 0.3 of the room when the tips are 0.05 D apart; a run's meshes, moved without this
#: bound, were 0.74 of the room away and gave forces off by 5e-2 sigma D.
MOVE_LIMIT = 0.3


def moved_mesh_fits(array, mesh, centres: np.ndarray, settings, limit: float = MOVE_LIMIT,
                    segments: bool = True) -> bool:
    """Whether a mesh built by :func:`make_mesh` (graded tip layers) and moved with the tips to
    ``centres`` still discretises them as a fresh mesh would: every tip within ``limit`` of its
    room of where the mesh was built (``mesh.built_centres``) and no tip needing more circle
    segments than the mesh has (:func:`tip_ring_segments` at ``centres``: tips that moved closer
    together need the finer angular resolution of their narrower gap; a mesh built when they were
    farther apart keeps the coarser one -- measured on that 2x2, 8 segments where 16 are needed
    put a force error of 5.5e-4 sigma D on tips 0.052 D apart, ten times a fresh mesh's).  Meshes
    without that record (no tip layers, old pickles) fit.  ``segments=False`` skips the second
    test (benchmarks/bench_pillars_warm_error.py separates the two)."""
    built = getattr(mesh, "built_centres", None)
    segs = getattr(mesh, "ring_segments", None)
    c = np.asarray(centres, dtype=float).reshape(-1, 2)
    if built is None or segs is None or len(built) != len(c):
        return True
    rho = array.tip_radius
    room = np.minimum(tip_room(array, built), tip_room(array, c)) - rho
    if np.any(np.linalg.norm(c - built, axis=1) > float(limit) * room):
        return False
    return not segments or bool(np.all(tip_ring_segments(array, c, settings) <= np.asarray(segs)))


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
