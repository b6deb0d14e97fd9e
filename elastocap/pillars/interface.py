"""Constant-mean-curvature liquid surface pinned on the tips of a pillar array.

Paper: Wei et al., Sec. III.B, Eqs. (2Dinterface) and (2DliquidVol).

Scaling (all quantities dimensionless)
--------------------------------------
* lengths by the pillar spacing ``D``: tip radius ``rho = R/D`` (paper 0.075), pillar
  length ``ell = L/D`` (paper 2.25), tip displacement ``X``, tip elevation ``h``;
* areas by ``D^2``, volumes by ``D^3``;
* liquid pressure (gauge, ambient = 0) by ``sigma / D``;
* forces by ``sigma * D``; tip stiffnesses (force per displacement) by ``sigma``;
* energies by ``sigma D^2`` (the surface energy is the interface area).

The bending stiffness of a pillar at the vertical state is ``3 EI / L^3``; in these units
``k_b = 3 EI / (sigma L^3) = 3 B / ell`` with the single elastocapillary group
``B = EI / (L^2 sigma D)`` that converts the elastica's forces (unit ``EI/L^2``) to ours.
For the paper (E = 0.2 GPa, R = 150 nm, L = 4.5 um, D = 2 um, sigma = 0.022 N/m, I =
pi R^4 / 4): ``B = 0.0892`` and ``k_b = 0.119`` (see :mod:`elastocap.pillars.stability`).

Equations solved
----------------
The surface ``z = S(x, y)`` over ``A`` = rectangle minus tip discs minimises the area
``int_A W dA``, ``W = sqrt(1 + |grad S|^2)``, at fixed liquid volume

    V = int_A S dA + pi rho^2 sum_i (h_i - ell)                   (2DliquidVol)

with ``S = h_i`` on tip circle ``i`` and ``dS/dn = 0`` on the walls.  The Euler-Lagrange
equation is

    div( grad S / W ) = - p                                      (2Dinterface)

where ``p`` is the *liquid* pressure (the Lagrange multiplier; ``p < 0`` for a surface
sagging below the tips, ``V < V_flat``).  The paper writes ``2 sigma H = +p`` with the same
left-hand side; with the liquid below the surface this is the liquid pressure with the
opposite sign (docs/errata/pillars-interface.md).

Weak form, unknowns ``(S, p)``:  ``int grad S . grad v / W - p int v = 0`` for all ``v``
vanishing on the tips, and the volume constraint.  The Jacobian
``grad u . grad v / W - (grad S . grad u)(grad S . grad v) / W^3`` is symmetric positive
definite; each Newton step solves the bordered system with one sparse LU (two right-hand
sides).

Discrete volume: the tip discs are replaced by inscribed polygons (P1) or curved
isoparametric cells (P2), of area ``a_i`` (computed from the discrete boundary).  The
thin slivers between the discrete and the true circle lie where ``S ~ h_i``, so

    V_h = int_{A_h} S dA + sum_i a_i h_i - N pi rho^2 ell

which is consistent to the geometric order and makes the flat surface at ``V_flat`` an
exact discrete solution (``p = 0``, zero forces) on any mesh.

Forces
------
``forces[i]`` is the horizontal force exerted *by the liquid surface on tip i* (the pull
of the contact line), ``F_i = oint nu cos(phi) ds`` with ``nu`` the unit normal of the tip
circle pointing into the liquid domain and ``cos(phi) = 1/W`` (on the contact line
``S = h_i`` is constant, so ``grad S`` is normal to the circle and ``1/W`` is the cosine of
the angle of the surface tangent with the horizontal).  It equals ``-dA/dX_i`` at fixed
volume and tip elevations (shape derivative; verified by finite differences in the
tests).  Two evaluations are offered (``InterfaceSolverSettings.force_method``):

* ``'contour'``: the contour integral above, with the finite-element gradient on the
  boundary cells (the paper's definition);
* ``'domain'``: the equivalent domain integral (Hadamard/Eshelby form) with a smooth
  cutoff ``chi_i`` around tip ``i``:
  ``F_i = - int [ (W - p S) grad chi_i - (grad S . grad chi_i) grad S / W ] dA``,
  which is the exact derivative of the *discrete* area under the mesh motion
  ``x -> x + dX chi_i(x)`` and converges faster.

Dynamics sign convention: with ``F_b`` the elastica's restoring force along ``X``,
``c dX/dt = F_sigma - F_b`` with ``F_sigma = forces``.

The module is pure: numpy, scipy, skfem and triangle only; no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
import skfem

from elastocap.errors import ConvergenceError, NoPinnedSurfaceError, PhysicalLimitError
from .mesh import (PillarArray, check_tip_positions, locate_points, make_mesh,
                   pillar_bases, tip_cutoff)

__all__ = [
    "InterfaceSolverSettings",
    "PRESETS",
    "PillarArray",
    "InterfaceSolution",
    "make_mesh",
    "flat_volume",
    "solve_interface",
    "existence_limit",
    "pressure_bound",
]


@dataclass(frozen=True)
class InterfaceSolverSettings:
    """Every numerical choice of the interface solver (all dimensionless).

    Mesh: ``mesh_size`` is the bulk edge length (spacings); edges on the tip circles have
    length ``mesh_size * tip_size_ratio`` (at least ``min_tip_segments`` per circle, at
    least 8);
    ``min_angle`` is Triangle's quality bound (degrees, at most 34).  ``mesh_size`` is an
    upper bound: the size grows from the tip circles with the distance to them (slope
    ``elastocap.pillars.mesh._GRADING``), so beyond about 0.3-0.45 spacings (depending on the
    preset and the mesh kind) a larger ``mesh_size`` no longer coarsens the mesh
    (:func:`elastocap.pillars.mesh.max_edge_length` gives the size actually reached).  ``element_order`` 1 (P1, straight
    cells) or 2 (P2, isoparametric curved tip edges).  ``quadrature_order`` ``None`` ->
    ``2 * element_order`` (+1 for the curved P2 map).

    Newton: stop when ``max|dS| < newton_tol`` and ``|dp| < newton_tol`` -- or when,
    after a full step, quadratic convergence predicts the next update below
    ``0.1 * newton_tol`` -- or when the merit ``sqrt(|residual|^2 + volume error^2)`` is at
    its round-off floor (a few ``eps`` times the residual's sum of absolute values, about
    ``eps ell sqrt(dofs)``; :meth:`_Discretisation.merit_floor`), below which no step can
    reduce it: then the state is a solution to working precision however small
    ``newton_tol`` is -- at most ``newton_max_iter`` iterations per continuation step.
    The step is scaled by ``damping`` and halved by a backtracking line search on the
    residual norm down to ``min_step``.  Linear algebra: sparse LU (SuperLU, column
    ordering ``ordering``) of the SPD Jacobian; with ``reuse_factorization`` the latest LU
    (kept across solves on the same mesh topology, e.g. a mesh moved with
    :func:`elastocap.pillars.mesh.moved_mesh`) preconditions conjugate gradients to relative
    tolerance ``cg_tol`` (inexact Newton), refactorising when CG needs more than
    ``cg_max_iter`` iterations.

    Continuation: the volume is ramped from the start state (the small-slope linear
    solution at the target volume, or the warm start) to the target in
    ``continuation_steps`` equal steps; a failed step is halved up to
    ``max_step_halvings`` times.

    Physical checks: a solution whose largest contact-line slope sine ``|grad S|/W``
    exceeds ``max_contact_sine`` (0.95: the surface within 18 deg of vertical at a tip
    edge; at 90 deg a wetting liquid depins, and the steep layer there is not resolved by
    the graph discretisation, so the threshold is kept where the numbers converge under
    refinement) raises :class:`NoPinnedSurfaceError`; so does a pressure beyond the
    force-balance bound ``|p| |A| < 2 pi rho N`` (necessary for any pinned graph).  A
    Newton failure whose last converged state is beyond ``near_limit_sine`` or
    ``near_limit_pull`` is also reported as :class:`NoPinnedSurfaceError` (the branch ends
    there), otherwise as :class:`ConvergenceError`.

    Forces: ``force_method`` ``'domain'`` (default; converges ~h^2.7 with P2) or
    ``'contour'`` (the paper's contour integral; ~h^1).  Both are always returned.
    """

    mesh_size: float = 0.3
    tip_size_ratio: float = 0.2
    min_tip_segments: int = 12
    min_angle: float = 25.0
    element_order: int = 2
    quadrature_order: int | None = None
    newton_tol: float = 1e-10
    newton_max_iter: int = 25
    damping: float = 1.0
    min_step: float = 1.0 / 64.0
    reuse_factorization: bool = True
    ordering: str = "COLAMD"
    cg_tol: float = 1e-7
    cg_max_iter: int = 40
    continuation_steps: int = 1
    max_step_halvings: int = 8
    max_contact_sine: float = 0.95
    near_limit_sine: float = 0.9
    near_limit_pull: float = 0.9
    force_method: str = "domain"

    def __post_init__(self):
        if self.element_order not in (1, 2):
            raise ValueError("element_order must be 1 or 2")
        if self.force_method not in ("contour", "domain"):
            raise ValueError("force_method must be 'contour' or 'domain'")
        if not 0.0 < self.damping <= 1.0:
            raise ValueError("damping must lie in (0, 1]")
        if not (self.mesh_size > 0 and self.tip_size_ratio > 0):
            raise ValueError("mesh sizes must be positive")
        if int(self.min_tip_segments) < 8:
            # a "circle" of 4 segments is a square with 64 % of the disc's area (P1), and
            # Triangle fails outright below 3: the tips would not be tips any more
            raise ValueError(f"min_tip_segments must be >= 8 (got {self.min_tip_segments}): with "
                             "fewer segments the tip circle is not resolved (P1 hole area off by "
                             "more than 10 %)")
        if not 0.0 <= self.min_angle <= 34.0:
            # Triangle's quality refinement usually does not terminate above ~34 deg
            raise ValueError(f"min_angle must lie in [0, 34] degrees (got {self.min_angle}): "
                             "Triangle's refinement does not terminate for larger bounds")
        if not self.newton_tol > 0 or int(self.newton_max_iter) < 1:
            raise ValueError("newton_tol must be positive and newton_max_iter >= 1")

    def refined(self, factor: float) -> "InterfaceSolverSettings":
        """Same settings with all mesh lengths divided by ``factor``."""
        return replace(self, mesh_size=self.mesh_size / factor,
                       min_tip_segments=int(np.ceil(self.min_tip_segments * factor)))


#: Accuracy presets (errors measured in benchmarks/bench_interface.py).
PRESETS: dict[str, InterfaceSolverSettings] = {
    "fast": InterfaceSolverSettings(mesh_size=0.5, tip_size_ratio=0.2, min_tip_segments=8,
                                    min_angle=25.0, element_order=2, newton_tol=1e-8),
    "default": InterfaceSolverSettings(),
    "accurate": InterfaceSolverSettings(mesh_size=0.15, tip_size_ratio=0.25,
                                        min_tip_segments=16, min_angle=28.0,
                                        element_order=2),
}


def flat_volume(array: PillarArray) -> float:
    """Liquid volume with all pillars vertical and a flat surface at ``z = ell``:
    ``V_flat = ell * (nx ny - N pi rho^2)`` (spacing^3)."""
    return float(array.pillar_length * array.domain_area)


def pressure_bound(array: PillarArray, domain_area: float | None = None) -> float:
    """Force-balance bound on the pressure: integrating (2Dinterface) over ``A`` gives
    ``p |A| = sum_i oint sin(phi_i) ds`` (walls carry no flux), so a graph pinned on the
    tips needs ``|p| < 2 pi rho N / |A|``."""
    area = array.domain_area if domain_area is None else domain_area
    return 2.0 * np.pi * array.tip_radius * array.n_pillars / area


# ----------------------------------------------------------------------------------------
# discretisation

#: the Newton merit counts as converged within this many round-off units of its attainable
#: floor (see :meth:`_Discretisation.merit_floor`; measured noise is ~0.3 unit)
_ROUNDOFF_FACTOR = 4.0


class _Discretisation:
    """Mesh, bases and the precomputed assembly data for one geometry."""

    def __init__(self, array, tip_positions, settings, mesh=None, centres=None, reuse=None):
        self.array = array
        self.settings = settings
        if centres is None:
            self.centres = check_tip_positions(array, tip_positions, 0.0)
        else:  # generic use (tests): ``array`` only needs n_pillars, tip_radius,
            self.centres = np.asarray(centres, dtype=float)  # pillar_length
        self.lu = None  # Jacobian factorisation, reused as a preconditioner
        self.mesh = make_mesh(array, tip_positions, settings) if mesh is None else mesh
        order = int(settings.element_order)
        elem = skfem.ElementTriP1() if order == 1 else skfem.ElementTriP2()
        q = settings.quadrature_order
        if q is None:
            q = 2 * order + (1 if order == 2 else 0)
        self.basis = skfem.Basis(self.mesh, elem, intorder=q)
        b = self.basis
        n = array.n_pillars
        self.N = b.N
        # tip boundary data
        tip_facets = [np.asarray(self.mesh.boundaries[f"tip{k}"]) for k in range(n)]
        self.tip_of_facet = np.concatenate([np.full(len(f), k) for k, f in enumerate(tip_facets)])
        all_tip = np.concatenate(tip_facets)
        self.fbasis = skfem.FacetBasis(self.mesh, elem, facets=all_tip, intorder=q + 1)
        # dofs on each tip circle: the facets' vertex dofs and (P2) edge dofs
        fv = self.mesh.facets[:, all_tip]  # (2, nf) vertex indices
        parts = [b.nodal_dofs[:, fv[0]], b.nodal_dofs[:, fv[1]]]
        if b.facet_dofs.size:
            parts.append(b.facet_dofs[:, all_tip])
        dofs_f = np.vstack(parts)  # (ndof per facet, nf)
        owner = np.broadcast_to(self.tip_of_facet, dofs_f.shape)
        self.dof_tip = np.full(self.N, -1)
        self.dof_tip[dofs_f.ravel()] = owner.ravel()
        self.dirichlet = np.nonzero(self.dof_tip >= 0)[0]
        self.free = np.nonzero(self.dof_tip < 0)[0]
        # cell data: gradients (nb, 2, ne, nq), values (nb, ne, nq), weights (ne, nq)
        self.dphi = np.array([bf[0].grad for bf in b.basis])
        self.phi = np.array([np.asarray(bf[0]) for bf in b.basis])  # DiscreteField is the values
        self.dx = b.dx
        self.edofs = b.element_dofs
        self.bvec = np.zeros(self.N)
        np.add.at(self.bvec, self.edofs, np.einsum("ieq,eq->ie", self.phi, self.dx))
        self.area = float(self.dx.sum())
        # discrete hole areas a_k = -1/2 oint (x - c_k) . n_Omega ds (n_Omega into the disc)
        fb = self.fbasis
        xq = np.asarray(fb.global_coordinates())  # (2, nf, nq)
        nrm = np.asarray(fb.normals)
        ck = self.centres[self.tip_of_facet].T[:, :, None]
        integrand = -0.5 * np.sum((xq - ck) * nrm, axis=0) * fb.dx
        self.hole_area = np.bincount(self.tip_of_facet, weights=integrand.sum(axis=1),
                                     minlength=n)
        self.fnormals = nrm
        self.fdx = fb.dx
        self.fdphi = np.array([bf[0].grad for bf in fb.basis])  # (nb, 2, nf, nq)
        self.fedofs = fb.element_dofs
        # sparsity of the reduced (free x free) Jacobian, precomputed once per topology
        nb = self.edofs.shape[0]
        self._pairs = [(i, j) for i in range(nb) for j in range(i, nb)]
        # dphi_i . dphi_j at the quadrature points, upper triangle (npairs, ne, nq)
        self._G = np.array([np.sum(self.dphi[i] * self.dphi[j], axis=0)
                            for i, j in self._pairs])
        if reuse is not None:
            self._keep, self._inv, self._nnz = reuse._keep, reuse._inv, reuse._nnz
            self._indices, self._indptr, self.nfree = (reuse._indices, reuse._indptr,
                                                       reuse.nfree)
        else:
            rows = np.repeat(self.edofs[:, None, :], nb, axis=1)  # (i, j, e) -> dof i
            cols = np.repeat(self.edofs[None, :, :], nb, axis=0)
            red = np.full(self.N, -1)
            red[self.free] = np.arange(len(self.free))
            rr, cc = red[rows].ravel(), red[cols].ravel()
            keep = (rr >= 0) & (cc >= 0)
            self._keep = keep
            nf = len(self.free)
            A = sp.csr_matrix((np.ones(int(keep.sum())), (rr[keep], cc[keep])), shape=(nf, nf))
            A.sum_duplicates()
            rows_p = np.repeat(np.arange(nf, dtype=np.int64), np.diff(A.indptr))
            pkeys = rows_p * nf + A.indices
            lin = rr[keep].astype(np.int64) * nf + cc[keep]
            self._inv = np.searchsorted(pkeys, lin)
            self._nnz = len(pkeys)
            self._indices = A.indices.astype(np.int32)
            self._indptr = A.indptr.astype(np.int32)
            self.nfree = nf

    # -- field helpers --------------------------------------------------------------
    def grad(self, S):
        return np.einsum("ikeq,ie->keq", self.dphi, S[self.edofs])

    def volume(self, S, heights):
        a = self.array
        return float(_dot(self.bvec, S) + _dot(self.hole_area, heights)
                     - a.n_pillars * np.pi * a.tip_radius ** 2 * a.pillar_length)

    def residual(self, S, p, linear=False):
        g = self.grad(S)
        W = 1.0 if linear else np.sqrt(1.0 + np.sum(g * g, axis=0))
        loc = np.einsum("ikeq,keq->ie", self.dphi, g * (self.dx / W)[None])
        r = np.zeros(self.N)
        np.add.at(r, self.edofs, loc)
        r -= p * self.bvec
        return r[self.free]

    def merit_floor(self, S, p, heights):
        """Round-off floor of the Newton merit ``sqrt(|r|^2 + g^2)`` at ``(S, p)``.

        The residual is a sum of terms ``dphi_i . grad S / W dx`` with ``grad S`` itself a
        sum of ``dphi_j S_j``; in floating point it is known only to about ``eps`` times
        the same sums taken over absolute values (``|grad S|`` is computed with an error
        ``~ eps sum_j |dphi_j| |S_j|`` and ``1/W <= 1``), however accurate ``S`` is.  The
        flat surface -- an exact discrete solution -- leaves a residual of ~0.3 times
        ``eps`` times that absolute sum on every mesh tried (h = 0.3 ... 0.025 D, P1 and
        P2), i.e. ``~ eps ell sqrt(N)``: 1.6e-13 to 6.5e-13 with the reference preset's
        48k dofs.  Likewise the volume is known to ``eps`` times the sum of the absolute
        values of its terms.  The floor is ``_ROUNDOFF_FACTOR`` (4) times these bounds, so
        a merit below it cannot be reduced by any Newton step: the state is a solution to
        the attainable accuracy.
        """
        eps = np.finfo(float).eps
        gabs = np.einsum("ikeq,ie->keq", np.abs(self.dphi), np.abs(S[self.edofs]))
        loc = np.einsum("ikeq,keq->ie", np.abs(self.dphi), gabs * self.dx[None])
        ra = np.zeros(self.N)
        np.add.at(ra, self.edofs, loc)
        ra += abs(p) * np.abs(self.bvec)
        ra = ra[self.free]
        a = self.array
        va = (_dot(np.abs(self.bvec), np.abs(S)) + _dot(np.abs(self.hole_area), np.abs(heights))
              + a.n_pillars * np.pi * a.tip_radius ** 2 * abs(a.pillar_length))
        return _ROUNDOFF_FACTOR * eps * float(np.sqrt(_dot(ra, ra) + va * va))

    def jacobian(self, S):
        g = self.grad(S)
        W2 = 1.0 + np.sum(g * g, axis=0)
        W = np.sqrt(W2)
        a = np.einsum("ikeq,keq->ieq", self.dphi, g)
        w1 = self.dx / W
        w3 = self.dx / (W * W2)
        nb = self.edofs.shape[0]
        K = np.empty((nb, nb, self.edofs.shape[1]))
        for p_, (i, j) in enumerate(self._pairs):
            kij = np.einsum("eq,eq->e", self._G[p_], w1) - np.einsum("eq,eq->e", a[i] * a[j], w3)
            K[i, j] = kij
            if i != j:
                K[j, i] = kij
        data = np.bincount(self._inv, weights=K.ravel()[self._keep], minlength=self._nnz)
        return sp.csr_matrix((data, self._indices, self._indptr),
                             shape=(self.nfree, self.nfree))

    def contour_data(self, S):
        """Per facet quadrature point: (grad S (2,nf,nq), W)."""
        g = np.einsum("ikfq,if->kfq", self.fdphi, S[self.fedofs])
        W = np.sqrt(1.0 + np.sum(g * g, axis=0))
        return g, W

    def contour_forces(self, S):
        _, W = self.contour_data(S)
        # nu (into the liquid) = - n_Omega
        val = -(self.fnormals / W[None]) * self.fdx[None]
        n = self.array.n_pillars
        F = np.zeros((n, 2))
        for c in range(2):
            F[:, c] = np.bincount(self.tip_of_facet, weights=val[c].sum(axis=1), minlength=n)
        return F

    def contact_sine(self, S):
        g, W = self.contour_data(S)
        sn = -np.sum(g * self.fnormals, axis=0) / W  # dS/dnu / W, signed
        return sn

    def _cutoff_data(self):
        """Smooth cutoffs chi_k (FE-interpolated on the dofs) for the domain-integral
        forces: per dof the tip whose support contains it (supports are disjoint) and
        chi there; per cell (up to two) tips whose chi is not constant on it and the
        gradient of that tip's interpolated chi at the quadrature points.  Cached."""
        if getattr(self, "_cut", None) is not None:
            return self._cut
        from scipy.spatial import cKDTree
        a = self.array
        x = self.basis.doflocs
        c = self.centres
        n = len(c)
        rho = a.tip_radius
        nx = getattr(a, "nx", np.inf)
        ny = getattr(a, "ny", np.inf)
        if n > 1:
            dd, _ = cKDTree(c).query(c, k=2)
            d_tip = dd[:, 1]
        else:
            d_tip = np.full(n, np.inf)
        room = np.minimum.reduce([0.5 * d_tip, c[:, 0], nx - c[:, 0], c[:, 1], ny - c[:, 1]])
        inner = rho + 0.1 * (room - rho)
        outer = rho + 0.9 * (room - rho)
        dist, k = cKDTree(c).query(x.T)
        s_ = np.clip((outer[k] - dist) / (outer[k] - inner[k]), 0.0, 1.0)
        chi = s_ * s_ * (3.0 - 2.0 * s_)
        label = np.where(dist < outer[k], k, -1)
        chi = np.where(label >= 0, chi, 0.0)
        lab_e = label[self.edofs]  # (nb, ne)
        chi_e = chi[self.edofs]
        out = []  # (cells, tip, grad chi) blocks
        kmax = lab_e.max(axis=0)
        kmin = np.where(lab_e >= 0, lab_e, np.iinfo(np.int64).max).min(axis=0)
        for which in (kmax, kmin):
            cells = np.nonzero((which >= 0) & (which < n))[0]
            if which is kmin:
                cells = cells[kmin[cells] != kmax[cells]]  # second tip of mixed cells
            tip = which[cells]
            ce = np.where(lab_e[:, cells] == tip[None, :], chi_e[:, cells], 0.0)
            keep = np.any(ce != ce[0:1], axis=0)
            cells, tip, ce = cells[keep], tip[keep], ce[:, keep]
            gc = np.einsum("ikeq,ie->keq", self.dphi[:, :, cells], ce)
            out.append((cells, tip, gc))
        self._cut = out
        return out

    def cutoff_values(self, k):
        """chi_k at the dofs (the mesh motion used by :func:`elastocap.pillars.mesh.moved_mesh`)."""
        return tip_cutoff(self.array, self.centres, k, self.basis.doflocs)

    def domain_forces(self, S, p):
        g = self.grad(S)
        W = np.sqrt(1.0 + np.sum(g * g, axis=0))
        Sq = np.einsum("ieq,ie->eq", self.phi, S[self.edofs])
        n = len(self.centres)
        F = np.zeros((n, 2))
        for cells, tip, gck in self._cutoff_data():
            gg = g[:, cells]
            Wk = W[cells]
            term = ((Wk - p * Sq[cells])[None] * gck
                    - np.sum(gg * gck, axis=0)[None] * gg / Wk[None])
            val = -np.sum(term * self.dx[cells][None], axis=2)  # (2, ncells)
            for comp in range(2):
                F[:, comp] += np.bincount(tip, weights=val[comp], minlength=n)
        return F

    def interface_area(self, S):
        g = self.grad(S)
        return float(np.sum(np.sqrt(1.0 + np.sum(g * g, axis=0)) * self.dx))

    def evaluate(self, S, x, fill=np.nan):
        """Values of the FE field at points ``x`` (2, m) (reference coordinates from the
        straight-sided cell: exact for P1, approximate in curved P2 boundary cells)."""
        nv = int(self.mesh.t.max()) + 1
        cells, bary = locate_points(self.mesh.doflocs[:, :nv], self.mesh.t, x)
        out = np.full(x.shape[1], fill, dtype=float)
        ok = cells >= 0
        if np.any(ok):
            X = bary[1:, ok]
            phis = np.array([self.basis.elem.lbasis(X, i)[0] for i in range(self.edofs.shape[0])])
            out[ok] = np.sum(phis * S[self.edofs[:, cells[ok]]], axis=0)
        return out, ok


# ----------------------------------------------------------------------------------------
# solution object


@dataclass
class InterfaceSolution:
    """Converged liquid surface (dimensionless, see module docstring).

    ``S`` holds the finite-element dofs on ``basis``; ``forces[i]`` is the horizontal
    force of the surface on tip ``i``; ``forces_contour`` / ``forces_domain`` are the two
    evaluations; ``contact_sine`` the largest ``|sin phi|`` on any contact line;
    ``pull_fraction = |p| |A| / (2 pi rho N)`` (must stay < 1).
    """

    mesh: skfem.Mesh
    basis: skfem.CellBasis
    S: np.ndarray
    pressure: float
    area: float
    volume: float
    forces: np.ndarray
    forces_contour: np.ndarray
    forces_domain: np.ndarray
    newton_iterations: int
    dofs: int
    contact_sine: float
    pull_fraction: float
    array: PillarArray
    tip_positions: np.ndarray
    tip_heights: np.ndarray
    settings: InterfaceSolverSettings
    _disc: _Discretisation = field(repr=False, default=None)

    def evaluate(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Surface height at points (NaN inside the tips / outside the mesh)."""
        pts = np.vstack([np.ravel(x), np.ravel(y)])
        v, _ = self._disc.evaluate(self.S, pts)
        return v.reshape(np.shape(x))

    def sample_grid(self, nx_pts: int, ny_pts: int):
        """Regular-grid samples for plotting: returns ``(x, y, S)`` with ``x`` of length
        ``nx_pts`` over ``[0, nx]``, ``y`` of length ``ny_pts``, ``S`` of shape
        ``(ny_pts, nx_pts)``, NaN inside the tip discs."""
        a = self.array
        x = np.linspace(0.0, a.nx, nx_pts)
        y = np.linspace(0.0, a.ny, ny_pts)
        Xg, Yg = np.meshgrid(x, y, indexing="xy")
        Z = self.evaluate(Xg, Yg)
        c = pillar_bases(a) + self.tip_positions
        for k in range(len(c)):
            Z[(Xg - c[k, 0]) ** 2 + (Yg - c[k, 1]) ** 2 < a.tip_radius ** 2] = np.nan
        return x, y, Z


# ----------------------------------------------------------------------------------------
# Newton solver


def _initial_linear(disc: _Discretisation, heights, volume):
    """Small-slope start: solve -Lap S = p, S = h_i on tips, int S = V (one linear solve)."""
    S = np.zeros(disc.N)
    S[disc.dirichlet] = heights[disc.dof_tip[disc.dirichlet]]
    K = disc.jacobian(np.zeros(disc.N))
    r0 = disc.residual(S, 0.0, linear=True)  # = K_ID S_D
    lu = spla.splu(K.tocsc(), permc_spec=disc.settings.ordering)
    disc.lu = lu
    b = disc.bvec[disc.free]
    x1 = lu.solve(r0)
    x2 = lu.solve(b)
    Sf0 = -x1  # harmonic (p = 0) extension
    S0 = S.copy()
    S0[disc.free] = Sf0
    g = disc.volume(S0, heights) - volume
    p = -g / _dot(b, x2)
    S0[disc.free] = Sf0 + p * x2
    return S0, p, disc.volume(S0, heights)


def _dot(a, b):
    """Inner product without BLAS (BLAS threading costs milliseconds per call on a
    loaded 2-core machine, more than the arithmetic)."""
    return float(np.einsum("i,i->", a, b))


def _pcg(K, rhs, lu, x0, rtol, maxiter):
    """Conjugate gradients for the SPD Jacobian, preconditioned by a (nearby) LU."""
    x = lu.solve(rhs) if x0 is None else x0.copy()
    r = rhs - K @ x
    nb = np.sqrt(_dot(rhs, rhs))
    if nb == 0.0:
        return np.zeros_like(rhs), 0, True
    z = lu.solve(r)
    d = z.copy()
    rz = _dot(r, z)
    for i in range(maxiter + 1):
        if np.sqrt(_dot(r, r)) <= rtol * nb:
            return x, i, True
        if i == maxiter:
            break
        Kd = K @ d
        dKd = _dot(d, Kd)
        if not dKd > 0.0:
            break
        alpha = rz / dKd
        x += alpha * d
        r -= alpha * Kd
        z = lu.solve(r)
        rz_new = _dot(r, z)
        d = z + (rz_new / rz) * d
        rz = rz_new
    return x, maxiter, False


def _newton(disc, S, p, heights, volume, settings, tol):
    """Damped Newton on (S, p) at fixed volume.  Returns (S, p, iterations) or raises
    ConvergenceError.

    Each step solves the bordered system [[K, -b], [-b^T, 0]] by two solves with the
    Jacobian K (SPD).  With ``reuse_factorization`` the LU of the first Jacobian (kept on
    ``disc`` and reused across solves on the same mesh topology) preconditions CG for the
    later ones; a fresh LU is taken whenever CG needs more than ``cg_max_iter``.
    """
    b = disc.bvec[disc.free]
    x2 = None

    def state(Sx, px):
        r = disc.residual(Sx, px)
        g = disc.volume(Sx, heights) - volume
        return r, g, np.sqrt(_dot(r, r) + g * g)

    r, g, m0 = state(S, p)
    prev_upd = None
    for it in range(1, settings.newton_max_iter + 1):
        if not np.isfinite(m0):
            raise ConvergenceError("non-finite residual in the interface Newton solve")
        # attainable accuracy: a merit at its round-off floor cannot be reduced further, so
        # the line search below would fail (or Newton wander by round-off updates) although
        # the state already is a solution to working precision -- accept it.  A fixed
        # absolute threshold cannot do this: the floor grows like eps ell sqrt(N)
        # (1.6e-13 .. 6.5e-13 with the reference preset's 48k dofs).
        floor = disc.merit_floor(S, p, heights)
        if m0 <= floor:
            return S, p, it - 1
        K = disc.jacobian(S)
        solved = False
        lu = disc.lu
        if lu is not None and settings.reuse_factorization:
            # inexact Newton: the volume constraint holds exactly after the step for
            # any x2 (b.dS = -g by construction), so x2 only needs a loose solve
            x1, _, ok1 = _pcg(K, r, lu, None, settings.cg_tol, settings.cg_max_iter)
            x2, _, ok2 = _pcg(K, b, lu, x2, max(settings.cg_tol, 1e-4),
                              settings.cg_max_iter)
            solved = ok1 and ok2
        if not solved:
            try:
                lu = spla.splu(K.tocsc(), permc_spec=settings.ordering)
            except RuntimeError as exc:  # singular factor
                raise ConvergenceError(f"singular interface Jacobian: {exc}") from exc
            disc.lu = lu
            x1 = lu.solve(r)
            x2 = lu.solve(b)
        # K dS - b dp = -r ; -b.dS = g   (dS on free dofs)
        dp = (_dot(b, x1) - g) / _dot(b, x2)
        dS = -x1 + x2 * dp
        step = settings.damping
        while True:
            St = S.copy()
            St[disc.free] += step * dS
            pt = p + step * dp
            rt, gt, mt = state(St, pt)
            if np.isfinite(mt) and (mt <= (1.0 - 1e-4 * step) * m0 or mt <= floor):
                break
            step *= 0.5
            if step < settings.min_step:
                raise ConvergenceError("interface Newton line search failed "
                                       f"(iteration {it}, merit {m0:.3e}, round-off floor "
                                       f"{floor:.1e})")
        S, p, r, g, m0 = St, pt, rt, gt, mt
        upd = max(step * np.max(np.abs(dS)), step * abs(dp))
        if upd < tol:
            return S, p, it
        # quadratic convergence: the next update would be ~ upd^2 / prev_upd
        if step == 1.0 and prev_upd is not None and upd < 0.1 * prev_upd \
                and upd * upd / prev_upd < 0.1 * tol:
            return S, p, it
        prev_upd = upd
    raise ConvergenceError(f"interface Newton did not converge in "
                           f"{settings.newton_max_iter} iterations (merit {m0:.3e})")


def _same_topology(disc, old) -> bool:
    return (old is not None and old.mesh.t.shape == disc.mesh.t.shape
            and type(old.mesh) is type(disc.mesh) and np.array_equal(old.mesh.t, disc.mesh.t)
            and old.N == disc.N and np.array_equal(old.free, disc.free))


def _warm_start(disc: _Discretisation, initial: InterfaceSolution, heights):
    old = initial._disc
    if _same_topology(disc, old):
        # moved mesh (same nodes, transported): keep the dofs and the factorisation
        S = initial.S.copy()
        S[disc.dirichlet] = heights[disc.dof_tip[disc.dirichlet]]
        disc.lu = old.lu
        return S, float(initial.pressure)
    x = disc.basis.doflocs
    vals, ok = old.evaluate(initial.S, x, fill=np.nan)
    if not np.all(ok):
        from scipy.spatial import cKDTree
        _, j = cKDTree(old.basis.doflocs.T).query(x[:, ~ok].T)
        vals[~ok] = initial.S[j]
    S = vals
    S[disc.dirichlet] = heights[disc.dof_tip[disc.dirichlet]]
    return S, float(initial.pressure)


def _state_checks(disc, S, p, settings):
    a = disc.array
    sines = disc.contact_sine(S)
    smax = float(np.max(np.abs(sines))) if sines.size else 0.0
    pull = abs(p) * disc.area / (2.0 * np.pi * a.tip_radius * a.n_pillars)
    return smax, pull


def _solve_core(disc, S, p, h, volume, settings, check_limits=True):
    """Continuation in V from the start state (S, p) to ``volume``, Newton at each step,
    physical checks.  Returns (S, p, total Newton iterations)."""
    array = disc.array
    Vflat = array.pillar_length * (getattr(array, "domain_area", 0.0) or 1.0)
    tol = settings.newton_tol
    V0 = disc.volume(S, h)
    total_it = 0
    nsteps = max(int(settings.continuation_steps), 1)
    s_done = 0.0
    ds = 1.0 / nsteps
    halvings = 0
    last = (S, p)
    while s_done < 1.0 - 1e-14:
        s_try = min(1.0, s_done + ds)
        Vt = V0 + s_try * (volume - V0)
        try:
            S1, p1, it = _newton(disc, last[0], last[1], h, Vt, settings,
                                 tol if s_try >= 1.0 else max(tol, 1e-6))
            total_it += it
            last = (S1, p1)
            s_done = s_try
            if check_limits:
                smax, pull = _state_checks(disc, S1, p1, settings)
                if pull >= 1.0 or smax > settings.max_contact_sine:
                    raise NoPinnedSurfaceError(
                        f"no pinned surface: at V={Vt:.6g} (V/V_flat="
                        f"{Vt / Vflat:.4f}) the contact-line slope reaches "
                        f"sin(phi)={smax:.4f} (limit {settings.max_contact_sine}) and "
                        f"|p||A|/(2 pi rho N)={pull:.4f} (must be < 1): the meniscus would "
                        "overhang the tip edge and depin")
        except ConvergenceError as exc:
            halvings += 1
            if halvings > settings.max_step_halvings:
                smax, pull = _state_checks(disc, *last, settings)
                if check_limits and (smax > settings.near_limit_sine
                                     or pull > settings.near_limit_pull):
                    raise NoPinnedSurfaceError(
                        f"no pinned surface found for V/V_flat="
                        f"{volume / Vflat:.4f}: the solution branch ends near "
                        f"V/V_flat={(V0 + s_done * (volume - V0)) / Vflat:.4f}"
                        f" with contact-line sin(phi)={smax:.3f}, pull fraction "
                        f"{pull:.3f}") from exc
                raise ConvergenceError(f"interface solve failed: {exc}") from exc
            ds *= 0.5
    S, p = last
    if check_limits and np.min(S) <= 0.0:
        raise PhysicalLimitError("the liquid surface touches the substrate (S <= 0)")
    return S, p, total_it


def solve_interface(array: PillarArray, tip_positions, tip_heights, volume: float,
                    settings: InterfaceSolverSettings = InterfaceSolverSettings(),
                    initial: InterfaceSolution | None = None,
                    mesh: skfem.Mesh | None = None,
                    check_limits: bool = True) -> InterfaceSolution:
    """Solve the pinned constant-mean-curvature surface at prescribed liquid volume.

    Parameters
    ----------
    array:
        Geometry (:class:`PillarArray`).
    tip_positions:
        Tip displacements ``X_i`` from the bases, shape ``(N, 2)`` (spacings).
    tip_heights:
        Tip elevations ``h_i``, shape ``(N,)`` (spacings); vertical pillars: ``ell``.
    volume:
        Liquid volume ``V`` of Eq. (2DliquidVol) (spacing^3); see :func:`flat_volume`.
    settings:
        :class:`InterfaceSolverSettings` (or an entry of :data:`PRESETS`).
    initial:
        A previous solution to warm start from (interpolated onto the new mesh).
    mesh:
        Optional pre-built mesh (e.g. from :func:`elastocap.pillars.mesh.moved_mesh`); its tips
        must match ``tip_positions``.
    check_limits:
        Apply the physical checks of :class:`InterfaceSolverSettings` (raise
        :class:`NoPinnedSurfaceError`).  Disable only to explore the limit itself.
    """
    n = array.n_pillars
    X = np.asarray(tip_positions, dtype=float).reshape(n, 2)
    h = np.asarray(tip_heights, dtype=float).reshape(-1)
    if h.size == 1:
        h = np.full(n, float(h[0]))
    if h.size != n:
        raise ValueError(f"expected {n} tip heights")
    if np.any(h <= 0):
        raise PhysicalLimitError("tip elevations must be positive")
    old = initial._disc if initial is not None else None
    reuse = None
    if (mesh is not None and old is not None and type(old.mesh) is type(mesh)
            and old.mesh.t.shape == mesh.t.shape and np.array_equal(old.mesh.t, mesh.t)
            and old.settings.element_order == settings.element_order
            and old.settings.quadrature_order == settings.quadrature_order):
        reuse = old  # moved mesh: same dofs, same sparsity
    disc = _Discretisation(array, X, settings, mesh=mesh, reuse=reuse)
    if initial is not None:
        S, p = _warm_start(disc, initial, h)
    else:
        S, p, _ = _initial_linear(disc, h, volume)
    S, p, total_it = _solve_core(disc, S, p, h, volume, settings, check_limits)
    Fc = disc.contour_forces(S)
    Fd = disc.domain_forces(S, p)
    smax, pull = _state_checks(disc, S, p, settings)
    return InterfaceSolution(
        mesh=disc.mesh, basis=disc.basis, S=S, pressure=float(p),
        area=disc.interface_area(S), volume=disc.volume(S, h),
        forces=Fd if settings.force_method == "domain" else Fc,
        forces_contour=Fc, forces_domain=Fd, newton_iterations=total_it, dofs=disc.N,
        contact_sine=smax, pull_fraction=pull, array=array, tip_positions=X,
        tip_heights=h, settings=settings, _disc=disc)


# ----------------------------------------------------------------------------------------
# existence limit


def existence_limit(array: PillarArray, tip_positions, tip_heights,
                    settings: InterfaceSolverSettings = InterfaceSolverSettings(),
                    step: float = 0.005, volume_tol: float = 2e-4) -> dict:
    """Range of ``V/V_flat`` over which a surface pinned on every tip exists.

    Continuation in ``V`` from ``V_flat`` downwards and upwards (Newton warm-started from
    the previous step, step halved on failure), stopping at the first of

    * ``'contact_sine'``: the largest contact-line ``|sin phi|`` exceeds
      ``settings.max_contact_sine``: the meniscus turns vertical at a tip edge, where a
      wetting liquid depins and the surface stops being a graph -- the actual limit (up
      to the resolution of the steep layer at the tip and the chosen threshold);
    * ``'pull'``: the force balance ``|p||A| < 2 pi rho N`` fails (necessary condition:
      beyond it no pinned graph can exist at all);
    * ``'newton'``: Newton stops converging.

    The limit is located to ``volume_tol`` in ``V/V_flat``.  A second pass continues past
    the contact-sine limit (checks off) to where the discrete solution violates the
    force balance, the volume below (above) which no pinned surface exists by the
    necessary condition -- on the discrete solution, which is under-resolved there, so
    treat it as indicative.

    Returns ``{'lower': {...}, 'upper': {...}, 'range': (v_lo, v_hi),
    'pressure_bound': 2 pi rho N/|A|, 'flat_volume': V_flat}`` with, per side,
    ``'volume_fraction'`` (last admissible ``V/V_flat``), ``'reason'``, ``'pressure'``,
    ``'contact_sine'``, ``'pull_fraction'`` there, and ``'force_balance_volume_fraction'``;
    and ``'path'``: the admissible states the continuation passed through (``V_flat`` and
    every accepted step of both sides, ascending in ``V``), as lists ``'volume_fraction'``,
    ``'pressure'``, ``'area'``, ``'contact_sine'``.  Away from the limits the steps are
    ``V/V_flat = 1 +- k step`` whatever the mesh, so paths of different meshes can be
    compared at equal volumes.
    """
    n = array.n_pillars
    h = np.asarray(tip_heights, dtype=float).reshape(-1)
    if h.size == 1:
        h = np.full(n, float(h[0]))
    Vf = flat_volume(array)
    base = solve_interface(array, tip_positions, h, Vf, settings, check_limits=False)
    disc = base._disc
    out = {"pressure_bound": pressure_bound(array), "flat_volume": Vf}
    path = {float(base.volume / Vf): (float(base.pressure), float(base.area),
                                      float(base.contact_sine))}

    def march(S, p, v, sign, use_sine):
        dv = step
        reason = None
        while dv > volume_tol:
            vt = v + sign * dv
            try:
                St, pt, _ = _newton(disc, S, p, h, vt * Vf, settings, settings.newton_tol)
            except ConvergenceError:
                reason = reason or "newton"
                dv *= 0.5
                continue
            smax, pull = _state_checks(disc, St, pt, settings)
            if pull >= 1.0:
                reason = "pull"
                dv *= 0.5
                continue
            if use_sine and smax > settings.max_contact_sine:
                reason = "contact_sine"
                dv *= 0.5
                continue
            S, p, v = St, pt, vt
            if use_sine:  # an admissible state (the second pass is past the limit)
                path[float(v)] = (float(p), disc.interface_area(S), smax)
            if abs(v - 1.0) > 1.0 or np.min(St) <= 0.0:  # nothing physical this far out
                reason = "unbounded"
                break
        return S, p, v, reason

    for side, sign in (("lower", -1.0), ("upper", 1.0)):
        S, p, v, reason = march(base.S, base.pressure, base.volume / Vf, sign, True)
        smax, pull = _state_checks(disc, S, p, settings)
        res = {"volume_fraction": float(v), "reason": reason, "pressure": float(p),
               "contact_sine": smax, "pull_fraction": pull}
        if reason == "contact_sine":
            _, _, v2, r2 = march(S, p, v, sign, False)
            # the discrete solution may never violate the force balance (it has no
            # vertical-slope singularity): then there is no bound to report
            res["force_balance_volume_fraction"] = None if r2 == "unbounded" else float(v2)
            res["force_balance_reason"] = r2
        else:
            res["force_balance_volume_fraction"] = float(v)
            res["force_balance_reason"] = reason
        out[side] = res
    out["range"] = (out["lower"]["volume_fraction"], out["upper"]["volume_fraction"])
    vs = sorted(path)
    out["path"] = {"volume_fraction": vs, "pressure": [path[v][0] for v in vs],
                   "area": [path[v][1] for v in vs], "contact_sine": [path[v][2] for v in vs]}
    return out
