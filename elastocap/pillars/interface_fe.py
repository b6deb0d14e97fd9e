"""Finite-element discretisation of the pinned-surface problem (mesh, bases, residual,
Jacobian, volume, contact-line data and the two force evaluations).

Split out of :mod:`elastocap.pillars.interface` (which documents the equations and the
scaling); pure numpy/scipy/skfem.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import skfem

from elastocap.errors import ConvergenceError
from . import _interface_kernels as _kern
from .mesh import (check_tip_positions, cutoff_radii, locate_points, make_mesh, nearest_tip,
                   tip_cutoff)


def _dot(a, b):
    """Inner product without BLAS (BLAS threading costs milliseconds per call on a
    loaded 2-core machine, more than the arithmetic)."""
    return float(np.einsum("i,i->", a, b))



#: the Newton merit counts as converged within this many round-off units of its attainable
#: floor (see :meth:`_Discretisation.merit_floor`; measured noise is ~0.3 unit)
_ROUNDOFF_FACTOR = 4.0


def _outside(X):
    """How far reference coordinates ``X`` (2, m) lie outside the reference triangle
    (minus the smallest barycentric coordinate; <= 0 inside)."""
    return -np.minimum(np.minimum(X[0], X[1]), 1.0 - X[0] - X[1])


class _IsoMapping(skfem.MappingIsoparametric):
    """skfem's isoparametric mapping with a robust inverse (used by ``FacetBasis``).

    ``FacetBasis`` locates its quadrature points in the cells by inverting the element
    map with Newton's method, from the cell centroid with the iterates clipped to the unit
    square, to an absolute 1e-12 in reference coordinates.  In the thin curved cells of a
    graded ring layer (a side bulging by the cell's own thickness) that start leaves the
    cell and diverges, and the attainable accuracy is ``eps |x| / thickness``, above
    1e-12.  Here: the start is the inverse of the straight-sided (affine) cell, no
    clipping, and a last update below 1e-8 is accepted when 1e-12 cannot be reached (the
    updates stall at ~4e-13 on the finest layers tried, ~4e-12 on 14x14): as soon as an
    update below 1e-8 is no smaller than half the previous one (round-off, not Newton's
    quadratic convergence), or after ``newton_max_iters``."""

    def invF(self, x, tind=None, newton_max_iters=50, newton_tol=1e-12):
        t = self.mesh.t if tind is None else self.mesh.t[:, tind]
        P = self.mesh.doflocs[:, t]  # (2, 3, ncells) corner positions
        A = np.stack([P[:, 1] - P[:, 0], P[:, 2] - P[:, 0]], axis=1)  # (2, 2, ncells)
        det = A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0]
        Ainv = np.array([[A[1, 1], -A[0, 1]], [-A[1, 0], A[0, 0]]]) / det
        X = np.einsum("ijk,jkl->ikl", Ainv, x - P[:, 0][:, :, None])
        err = np.inf
        for _ in range(newton_max_iters):
            F = self.F(X, tind)
            invDF = self.invDF(X, tind)
            dX = np.einsum("ijkl,jkl->ikl", invDF, x - F)
            X = X + dX
            prev, err = err, (float(np.max(np.abs(dX))) if dX.size else 0.0)
            if err < newton_tol:
                return X
            # converged to round-off: the updates stop shrinking (quadratically) below 1e-8;
            # measured on the 14x14 default mesh 4.6e-1, 2.5e-4, 4.5e-8, 4.4e-12, then
            # 3.4e-12 .. 4.0e-12 for the 46 remaining iterations, 90 % of the cost of the
            # FacetBasis (2 s CPU of a cold 14x14 solve)
            if err < 1e-8 and err > 0.5 * prev:
                return X
        if err < 1e-8:
            return X
        raise ConvergenceError(f"inverse element map did not converge (last update {err:.1e})")


def _iso_geometry(doflocs, gdofs, dN, W):
    """Gradients (nb, 2, nc, nq) and weights (nc, nq) of an isoparametric element map on the
    cells with geometry dofs ``gdofs`` (nb, nc): ``J = dx/dX`` from the reference gradients
    ``dN`` (nb, 2, nq), ``grad phi_i = J^-T dN_i``, ``dx = |det J| W`` (as scikit-fem's
    ``MappingIsoparametric`` and ``ElementH1.gbasis``, vectorised over the cells)."""
    xe = doflocs[:, gdofs]  # (2, nb, nc)
    J = np.einsum("aic,ibq->abcq", xe, dN)  # J[a, b] = d x_a / d X_b
    det = J[0, 0] * J[1, 1] - J[0, 1] * J[1, 0]
    if np.any(det == 0.0):
        raise ConvergenceError("degenerate cell in the moved mesh (zero Jacobian determinant)")
    inv = np.empty_like(J)
    inv[0, 0], inv[0, 1] = J[1, 1] / det, -J[0, 1] / det
    inv[1, 0], inv[1, 1] = -J[1, 0] / det, J[0, 0] / det
    dphi = np.einsum("ijcq,kiq->kjcq", inv, dN)
    return dphi, np.abs(det) * W[None, :]


def _tip_cells_translated(mesh, old, centres, rtol=1e-13) -> bool:
    """Whether ``mesh`` (same topology as ``old.mesh``) differs from it on the cells along
    the tip circles by a translation of each cell with its tip, to ``rtol``."""
    tind = getattr(old, "_ftind", None)
    if tind is None or old.mesh.doflocs.shape != mesh.doflocs.shape:
        return False
    gd = mesh.dofs.element_dofs[:, tind]  # (nb, nf) geometry dofs of the tip cells
    disp = mesh.doflocs[:, gd] - old.mesh.doflocs[:, gd]  # (2, nb, nf)
    D = (np.asarray(centres) - old.centres)[old.tip_of_facet].T[:, None, :]  # (2, 1, nf)
    scale = max(1.0, float(np.abs(mesh.doflocs).max()))
    return bool(np.all(np.abs(disp - D) <= rtol * scale))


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
        self.lu_stale = False  # replace it at the next Newton iteration (CG needed too many)
        self.chord_steps = 0  # chord steps (solves with the kept factor, no assembly) done here
        self.floor_hint = None  # the last merit round-off floor computed on this topology
        self.mesh = make_mesh(array, tip_positions, settings) if mesh is None else mesh
        order = int(settings.element_order)
        elem = skfem.ElementTriP1() if order == 1 else skfem.ElementTriP2()
        q = settings.quadrature_order
        if q is None:
            q = 2 * order + (1 if order == 2 else 0)
        self.elem, self.intorder = elem, q
        n = array.n_pillars
        # tip boundary data
        tip_facets = [np.asarray(self.mesh.boundaries[f"tip{k}"]) for k in range(n)]
        self.tip_of_facet = np.concatenate([np.full(len(f), k) for k, f in enumerate(tip_facets)])
        all_tip = np.concatenate(tip_facets)
        moved = (reuse is not None and not self.mesh.affine and reuse._ref is not None
                 and type(reuse.mesh) is type(self.mesh))
        if moved:
            # the same topology moved (moved_mesh): dofs and reference data from ``reuse``,
            # the cell geometry recomputed only on the cells that did not move rigidly, and
            # scikit-fem's Basis built only if asked for (``basis``)
            self._basis = None
            self._cell_data_moved(reuse)
        elif order == 2 and isinstance(self.mesh, skfem.MeshTri2) and not _kern.DISABLED:
            # a fresh curved P2 mesh: the cell data from the isoparametric map (the compiled
            # loop of moved meshes), scikit-fem's Basis built only if asked for
            self._basis = None
            self._cell_data_fresh()
        else:
            self._basis = skfem.Basis(self.mesh, elem, intorder=q)
            self._cell_data(self._basis)
        translated = reuse is not None and _tip_cells_translated(self.mesh, reuse, self.centres)
        own_facets = (not translated and order == 2 and isinstance(self.mesh, skfem.MeshTri2)
                      and not _kern.DISABLED)
        if translated or own_facets:
            self.fbasis = None
        else:
            fmap = None if self.mesh.affine else _IsoMapping(self.mesh, self.mesh.elem(),
                                                              self.mesh.bndelem)
            self.fbasis = skfem.FacetBasis(self.mesh, elem, facets=all_tip, intorder=q + 1,
                                           mapping=fmap)
        if moved:
            self.dof_tip, self.dirichlet, self.free = reuse.dof_tip, reuse.dirichlet, reuse.free
        else:
            b = self._basis if self._basis is not None else self.mesh.dofs  # same numbering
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
        self.bvec = np.bincount(self.edofs.ravel(), weights=np.einsum(
            "ieq,eq->ie", self.phi, self.dx).ravel(), minlength=self.N)
        self.area = float(self.dx.sum())
        if translated:
            # every cell on a tip circle moved rigidly with its tip (the mesh motion is a
            # translation inside the cutoff's inner radius): normals, line elements,
            # gradients and the hole areas are those of ``reuse`` (to rounding)
            for name in ("hole_area", "fnormals", "fdx", "fdphi", "fedofs", "_ftind"):
                setattr(self, name, getattr(reuse, name))
        else:
            if own_facets:
                xq, nrm, self.fdx, self.fdphi, self.fedofs, self._ftind = self._facet_data(all_tip, q + 1)
            else:
                fb = self.fbasis
                xq = np.asarray(fb.global_coordinates())  # (2, nf, nq)
                nrm = np.asarray(fb.normals)
                self.fdx = fb.dx
                self.fdphi = np.array([bf[0].grad for bf in fb.basis])  # (nb, 2, nf, nq)
                self.fedofs = fb.element_dofs
                self._ftind = np.asarray(fb.tind)
            # discrete hole areas a_k = -1/2 oint (x - c_k) . n_Omega ds (n_Omega into the disc)
            ck = self.centres[self.tip_of_facet].T[:, :, None]
            integrand = -0.5 * np.sum((xq - ck) * nrm, axis=0) * self.fdx
            self.hole_area = np.bincount(self.tip_of_facet, weights=integrand.sum(axis=1),
                                         minlength=n)
            self.fnormals = nrm
        # sparsity of the reduced (free x free) Jacobian, precomputed once per topology
        nb = self.edofs.shape[0]
        if reuse is not None:
            self._keep, self._inv, self._nnz = reuse._keep, reuse._inv, reuse._nnz
            self._slot = getattr(reuse, "_slot", None)
            self._chol = getattr(reuse, "_chol", None)  # CHOLMOD's symbolic analysis
            # the merit's round-off floor at the last state of ``reuse`` (it changes little
            # with the state and the mesh motion): the chord phase refreshes it only near it
            self.floor_hint = getattr(reuse, "floor_hint", None)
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
            # CSR structure (row-major sorted keys) and the slot of every local entry in
            # one sort: key = row * nf + column
            lin = rr[keep].astype(np.int64) * nf + cc[keep]
            pkeys, inv = np.unique(lin, return_inverse=True)
            self._inv = inv.reshape(-1)
            self._nnz = len(pkeys)
            self._indices = (pkeys % nf).astype(np.int32)
            self._indptr = np.concatenate([[0], np.cumsum(np.bincount(pkeys // nf, minlength=nf))]
                                          ).astype(np.int32)
            self.nfree = nf

    def _facet_data(self, facets, intorder):
        """Quadrature data on the boundary ``facets`` of a curved P2 mesh without scikit-fem's
        ``FacetBasis``: ``(x (2, nf, nq), outward normals (2, nf, nq), line weights (nf, nq),
        basis gradients (nb, 2, nf, nq), cell dofs (nb, nf), cells (nf))``.

        Each facet is the side ``k`` of its one cell (scikit-fem's ``t2f``: sides 0-1, 1-2,
        0-2), so its Gauss points (``get_quadrature`` on the reference line, as ``FacetBasis``)
        have known reference coordinates in the cell: no inverse of the element map (which
        ``FacetBasis`` solves by Newton at every point, 0.2-0.3 s on the 14x14 dynamics mesh).
        The map's Jacobian ``J`` there gives the tangent ``J t_k``, the line element ``|J t_k|``,
        the outward normal ``J^-T n_k`` (normalised) and ``grad phi_i = J^-T grad_ref phi_i``."""
        from skfem.quadrature import get_quadrature

        m = self.mesh
        facets = np.asarray(facets, dtype=np.int64)
        cells = m.f2t[0, facets]
        side = np.argmax(m.t2f[:, cells] == facets[None, :], axis=0)
        s, w = get_quadrature(m.brefdom, intorder)
        s = s[0]
        nq, nf, nb = len(s), len(facets), 6
        ref = {0: (np.vstack([s, 0 * s]), np.array([1.0, 0.0])),
               1: (np.vstack([1 - s, s]), np.array([-1.0, 1.0])),
               2: (np.vstack([0 * s, s]), np.array([0.0, 1.0]))}
        nref = {0: np.array([0.0, -1.0]), 1: np.array([1.0, 1.0]), 2: np.array([-1.0, 0.0])}
        gd = m.dofs.element_dofs[:, cells]  # (nb, nf)
        xe = m.doflocs[:, gd]  # (2, nb, nf)
        x = np.zeros((2, nf, nq))
        nrm = np.zeros((2, nf, nq))
        dx = np.zeros((nf, nq))
        dphi = np.zeros((nb, 2, nf, nq))
        for k, (Xk, tk) in ref.items():
            sel = np.nonzero(side == k)[0]
            if sel.size == 0:
                continue
            vals = [self.elem.lbasis(Xk, i) for i in range(nb)]
            ph = np.array([v[0] for v in vals])  # (nb, nq)
            dN = np.array([v[1] for v in vals])  # (nb, 2, nq)
            xs = xe[:, :, sel]  # (2, nb, ns)
            x[:, sel] = np.einsum("aib,iq->abq", xs, ph)
            J = np.einsum("aib,icq->acbq", xs, dN)  # J[a, c] = d x_a / d X_c, (2, 2, ns, nq)
            det = J[0, 0] * J[1, 1] - J[0, 1] * J[1, 0]
            T = np.einsum("acbq,c->abq", J, tk)
            L = np.sqrt(T[0] ** 2 + T[1] ** 2)
            dx[sel] = L * w[None, :]
            inv = np.array([[J[1, 1], -J[0, 1]], [-J[1, 0], J[0, 0]]]) / det[None, None]
            # the outward normal is a covector: n ~ J^-T n_ref (n . J dX = n_ref . dX keeps the
            # sign of every direction into the cell, whatever the cell's orientation)
            nvec = np.einsum("cabq,c->abq", inv, nref[k])
            nrm[:, sel] = nvec / np.sqrt(nvec[0] ** 2 + nvec[1] ** 2)[None]
            # grad phi_i = J^-T dN_i: (grad phi)_a = sum_c inv[c, a] dN_c
            dphi[:, :, sel] = np.einsum("cabq,icq->iabq", inv, dN)
        return x, nrm, dx, dphi, np.asarray(m.dofs.element_dofs[:, cells]), cells

    @property
    def basis(self):
        """scikit-fem's Basis on this mesh (built on first use for a moved mesh)."""
        if self._basis is None:
            self._basis = skfem.Basis(self.mesh, self.elem, intorder=self.intorder)
        return self._basis

    def _cell_data(self, b):
        """Cell data from a scikit-fem basis: gradients ``dphi`` (nb, 2, ne, nq), values
        ``phi`` (nb, ne, nq), weights ``dx`` (ne, nq), dofs, and for the isoparametric P2 map
        the reference data that :meth:`_cell_data_moved` uses."""
        self.N = b.N
        self.dphi = np.array([bf[0].grad for bf in b.basis])
        self.phi = np.array([np.asarray(bf[0]) for bf in b.basis])  # DiscreteField is the values
        self.dx = np.ascontiguousarray(b.dx, dtype=float)
        self.edofs = np.ascontiguousarray(b.element_dofs, dtype=np.int64)
        self.doflocs = b.doflocs
        self._ref = None
        gd = self.mesh.dofs.element_dofs
        if (not self.mesh.affine and type(self.mesh.elem()) is type(self.elem)
                and np.array_equal(gd, self.edofs)):
            X, W = b.X, b.W
            dN = np.array([self.elem.lbasis(X, i)[1] for i in range(self.edofs.shape[0])])
            self._ref = (X, W, dN)

    def _cell_data_fresh(self):
        """Cell data of a new isoparametric P2 mesh without scikit-fem's ``Basis``: its dofs are
        the mesh's geometry dofs (``mesh.dofs``, the numbering ``Basis`` gives ``ElementTriP2`` on
        ``MeshTri2``), the quadrature rule ``skfem.quadrature.get_quadrature`` (as ``Basis``),
        values ``phi`` from the reference element, gradients and weights from the map
        (:func:`elastocap.pillars._interface_kernels.iso_geometry`, scikit-fem's formulas; they
        agree to rounding, tests/pillars/test_interface_speed.py).  On the 14x14 dynamics mesh
        ``Basis`` took 0.2-0.4 s of every solve on a new mesh."""
        from skfem.quadrature import get_quadrature

        m = self.mesh
        X, W = get_quadrature(m.refdom, self.intorder)
        nb = 6
        vals = [self.elem.lbasis(X, i) for i in range(nb)]
        dN = np.ascontiguousarray(np.array([v[1] for v in vals]), dtype=float)  # (nb, 2, nq)
        W = np.ascontiguousarray(W, dtype=float)
        gd = np.ascontiguousarray(m.dofs.element_dofs, dtype=np.int64)
        ne = gd.shape[1]
        self.N = int(m.doflocs.shape[1])
        self.edofs = gd
        self.phi = np.ascontiguousarray(np.broadcast_to(
            np.array([v[0] for v in vals])[:, None, :], (nb, ne, len(W))))
        self.doflocs = m.doflocs
        self._ref = (X, W, dN)
        self.dphi, self.dx, ok = _kern.iso_geometry(np.ascontiguousarray(m.doflocs, dtype=float), gd, dN, W)
        if not ok:
            raise ConvergenceError("degenerate cell in the mesh (zero Jacobian determinant)")

    def _cell_data_moved(self, old):
        """Cell data of a moved mesh with the topology of ``old.mesh``: the values, dofs
        and the reference data are ``old``'s; gradients and weights are recomputed on every
        cell from the isoparametric map (scikit-fem's formulas, :func:`_iso_geometry`, as a
        compiled loop: one pass, cheaper than finding the rigidly translated cells and
        copying their old data)."""
        self.N, self.phi, self.edofs, self._ref = old.N, old.phi, old.edofs, old._ref
        self.doflocs = self.mesh.doflocs  # the P2 dofs are the geometry dofs (checked in _cell_data)
        X, W, dN = self._ref
        gd = np.ascontiguousarray(self.mesh.dofs.element_dofs, dtype=np.int64)
        self.dphi, self.dx, ok = _kern.iso_geometry(np.ascontiguousarray(self.mesh.doflocs, dtype=float),
                                                    gd, np.ascontiguousarray(dN, dtype=float),
                                                    np.ascontiguousarray(W, dtype=float))
        if not ok:
            raise ConvergenceError("degenerate cell in the moved mesh (zero Jacobian determinant)")

    # -- field helpers --------------------------------------------------------------
    def grad(self, S):
        return np.einsum("ikeq,ie->keq", self.dphi, S[self.edofs])

    def volume(self, S, heights):
        a = self.array
        return float(_dot(self.bvec, S) + _dot(self.hole_area, heights)
                     - a.n_pillars * np.pi * a.tip_radius ** 2 * a.pillar_length)

    def _kernel_args(self, S):
        return (self.dphi, self.dx, self.edofs, np.ascontiguousarray(S, dtype=float))

    def residual(self, S, p, linear=False):
        """``int grad v . grad S / W - p int v`` on the free dofs (compiled cell loop,
        :func:`elastocap.pillars._interface_kernels.residual_full`)."""
        r = _kern.residual_full(*self._kernel_args(S), self.N, bool(linear))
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
        ra = _kern.residual_abs_full(*self._kernel_args(S), self.N)
        ra += abs(p) * np.abs(self.bvec)
        ra = ra[self.free]
        a = self.array
        va = (_dot(np.abs(self.bvec), np.abs(S)) + _dot(np.abs(self.hole_area), np.abs(heights))
              + a.n_pillars * np.pi * a.tip_radius ** 2 * abs(a.pillar_length))
        self.floor_hint = _ROUNDOFF_FACTOR * eps * float(np.sqrt(_dot(ra, ra) + va * va))
        return self.floor_hint

    def jacobian(self, S):
        """Reduced Jacobian ``int grad u . M grad v``, ``M = I/W - grad S grad S^T / W^3``
        (the 2x2 tensor at every quadrature point; one pass over the cells)."""
        if getattr(self, "_slot", None) is None:
            nb, ne = self.edofs.shape
            slot = np.full(nb * nb * ne, -1, dtype=np.int64)
            slot[self._keep] = self._inv
            self._slot = slot.reshape(nb, nb, ne)
        data = _kern.jacobian_data(*self._kernel_args(S), self._slot, self._nnz)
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

    def _cutoff_dofs(self):
        """Smooth cutoffs chi_k (FE-interpolated on the dofs) for the domain-integral
        forces: per dof the tip whose support contains it (supports are disjoint, -1
        outside every support) and chi there.  Cached."""
        if getattr(self, "_cutd", None) is not None:
            return self._cutd
        a = self.array
        c = self.centres
        inner, outer = cutoff_radii(a, c)
        dist, k = nearest_tip(a, c, self.doflocs)
        s_ = np.clip((outer[k] - dist) / (outer[k] - inner[k]), 0.0, 1.0)
        chi = s_ * s_ * (3.0 - 2.0 * s_)
        label = np.where(dist < outer[k], k, -1)
        chi = np.where(label >= 0, chi, 0.0)
        self._cutd = (np.ascontiguousarray(label, dtype=np.int64), np.ascontiguousarray(chi))
        return self._cutd

    def _cutoff_data(self):
        """The cutoffs of :meth:`_cutoff_dofs` per cell: (up to two) tips whose chi is not
        constant on it and the gradient of that tip's interpolated chi at the quadrature
        points (the numpy formulas of :meth:`domain_forces_numpy`).  Cached."""
        if getattr(self, "_cut", None) is not None:
            return self._cut
        n = len(self.centres)
        label, chi = self._cutoff_dofs()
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
        return tip_cutoff(self.array, self.centres, k, self.doflocs)

    def forces_and_area(self, S, p):
        """``(domain_forces(S, p), interface_area(S))`` in one compiled pass over the cells
        (:func:`elastocap.pillars._interface_kernels.forces_and_area`; the numpy formulas
        :meth:`domain_forces_numpy` and :meth:`interface_area_numpy` with
        ``ELASTOCAP_NO_JIT``)."""
        if _kern.DISABLED:
            return self.domain_forces_numpy(S, p), self.interface_area_numpy(S)
        label, chi = self._cutoff_dofs()
        F, area = _kern.forces_and_area(self.dphi, self.phi, self.dx, self.edofs,
                                        np.ascontiguousarray(S, dtype=float), float(p),
                                        label, chi, len(self.centres))
        return F, float(area)

    def domain_forces(self, S, p):
        return self.forces_and_area(S, p)[0]

    def interface_area(self, S):
        return self.forces_and_area(S, 0.0)[1]

    def domain_forces_numpy(self, S, p):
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

    def interface_area_numpy(self, S):
        g = self.grad(S)
        return float(np.sum(np.sqrt(1.0 + np.sum(g * g, axis=0)) * self.dx))

    def _reference_coordinates(self, cells, X, x, iterations=4):
        """Reference coordinates of the points ``x`` (2, m) in the curved (isoparametric P2)
        cells ``cells``: Newton on the element map ``F(X) = sum_i x_i phi_i(X)`` from ``X``
        (those of the straight-sided cell), a fixed number of vectorised steps.

        In the graded ring layers the straight-sided coordinates are far off: a ring edge
        (1/16 of a circle of radius ~0.1 D) bulges by ~1.4e-3 D, half the thickness of the
        first ring of the fast preset's layer near the existence limit, so a warm start
        interpolated with them onto a new mesh had a Newton residual of ~0.4 (more than a cold
        start's small-slope surface needs iterations).  Points that the straight cell
        located but that lie just across its curved side get coordinates slightly outside
        the reference triangle: the cell's polynomial extended a little (smooth), which is
        as good for a start.  Returns the coordinates (``inf`` where a step diverged)."""
        gd = self.mesh.dofs.element_dofs[:, cells]  # (nb, m) geometry dofs
        xe = self.mesh.doflocs[:, gd]  # (2, nb, m)
        nb = gd.shape[0]
        for _ in range(iterations):
            F = np.zeros_like(x)
            J = np.zeros((2, 2, x.shape[1]))
            for i in range(nb):
                ph, dph = self.mesh.elem().lbasis(X, i)
                F += xe[:, i] * ph
                J += xe[:, i][:, None, :] * dph[None, :, :]
            det = J[0, 0] * J[1, 1] - J[0, 1] * J[1, 0]
            rx, ry = x[0] - F[0], x[1] - F[1]
            with np.errstate(divide="ignore", invalid="ignore"):
                dX = np.array([J[1, 1] * rx - J[0, 1] * ry, -J[1, 0] * rx + J[0, 0] * ry]) / det
            X = X + dX
        X[:, ~np.all(np.isfinite(X), axis=0)] = np.inf  # no preimage found: outside
        return X

    def _curved_cells(self):
        """Cells whose P2 geometry is curved (an edge midpoint off the chord by more than
        1e-12 of the edge), cached."""
        if getattr(self, "_curved", None) is None:
            t = self.mesh.t
            gd = self.mesh.dofs.element_dofs
            P = self.mesh.doflocs
            dev = np.zeros(t.shape[1])
            for k, (i, j) in enumerate(((0, 1), (1, 2), (0, 2))):
                mid = 0.5 * (P[:, t[i]] + P[:, t[j]])
                L = np.linalg.norm(P[:, t[i]] - P[:, t[j]], axis=0)
                dev = np.maximum(dev, np.linalg.norm(P[:, gd[3 + k]] - mid, axis=0) / L)
            self._curved = dev > 1e-12
        return self._curved

    #: a point is located in the cell whose curved map holds it best when it lies outside that
    #: cell by at most this (reference units): the cell's polynomial extended that far (the
    #: slivers between a tip circle and its chords, or round-off on shared sides)
    LOCATE_SLACK = 0.05

    def _locate_curved_compiled(self, x, k=8):
        """Cell and reference coordinates of the points ``x`` (2, m) in the curved P2 mesh, as one
        compiled loop (:func:`elastocap.pillars._interface_kernels.p2_locate`): candidates the
        ``k`` cells with the nearest centroids (24 for the points none of them holds), in each
        the straight-sided coordinates refined by Newton on the cell's own map where it is
        curved, the best holder kept; ``-1`` where none holds the point within
        :attr:`LOCATE_SLACK` (inside a tip disc, outside the domain)."""
        from scipy.spatial import cKDTree

        nv = int(self.mesh.t.max()) + 1
        if getattr(self, "_centroid_tree", None) is None:
            self._centroid_tree = cKDTree(self.mesh.doflocs[:, :nv][:, self.mesh.t].mean(axis=1).T)
        args = (np.ascontiguousarray(self.mesh.doflocs, dtype=float),
                np.ascontiguousarray(self.mesh.dofs.element_dofs, dtype=np.int64),
                np.ascontiguousarray(self.mesh.t, dtype=np.int64))
        curved = np.ascontiguousarray(self._curved_cells())
        x = np.ascontiguousarray(x, dtype=float)
        ne = self.mesh.t.shape[1]

        def run(pts, kk):
            kk = min(kk, ne)
            _, cand = self._centroid_tree.query(pts.T, k=kk)
            cand = np.ascontiguousarray(np.asarray(cand).reshape(pts.shape[1], kk), dtype=np.int64)
            return _kern.p2_locate(*args, cand, pts, 6, curved)

        cells, X, o = run(x, k)
        miss = np.nonzero(o > self.LOCATE_SLACK)[0]
        if miss.size and k < min(24, ne):
            c2, X2, o2 = run(np.ascontiguousarray(x[:, miss]), 24)
            better = o2 < o[miss]
            cells[miss[better]], X[:, miss[better]], o[miss[better]] = c2[better], X2[:, better], o2[better]
        cells = np.where(o <= self.LOCATE_SLACK, cells, -1)
        return cells, X

    def _curved_locate(self, x, cells, X, k=6):
        """For points ``x`` (2, m) whose coordinates ``X`` in their straight-located cell
        ``cells`` lie outside the reference triangle: the cell among the ``k`` nearest (by
        centroid) whose curved map holds the point best (largest smallest barycentric
        coordinate), and the point's coordinates there."""
        from scipy.spatial import cKDTree

        if getattr(self, "_centroid_tree", None) is None:
            nv = int(self.mesh.t.max()) + 1
            self._centroid_tree = cKDTree(self.mesh.doflocs[:, :nv][:, self.mesh.t].mean(axis=1).T)
        k = min(k, self.mesh.t.shape[1])
        _, cand = self._centroid_tree.query(x.T, k=k)
        cand = np.asarray(cand).reshape(x.shape[1], k)
        with np.errstate(invalid="ignore"):
            best_c, best_X, best = cells.copy(), X.copy(), -_outside(X)
        nv = int(self.mesh.t.max()) + 1
        for j in range(k):
            e = cand[:, j]
            P = self.mesh.doflocs[:, :nv][:, self.mesh.t[:, e]]  # (2, 3, m)
            v0, v1, v2 = P[:, 1] - P[:, 0], P[:, 2] - P[:, 0], x - P[:, 0]
            det = v0[0] * v1[1] - v0[1] * v1[0]
            X0 = np.array([(v2[0] * v1[1] - v2[1] * v1[0]) / det, (v0[0] * v2[1] - v0[1] * v2[0]) / det])
            Xe = self._reference_coordinates(e, X0, x)
            with np.errstate(invalid="ignore"):
                m = -_outside(Xe)
            better = m > best
            best = np.where(better, m, best)
            best_c = np.where(better, e, best_c)
            best_X = np.where(better[None], Xe, best_X)
        return best_c, best_X

    def evaluate(self, S, x, fill=np.nan):
        """Values of the FE field at points ``x`` (2, m) and whether each was located.

        P1 (straight cells): the barycentric coordinates of the containing triangle.  Curved
        P2 meshes: the cell whose own (isoparametric) map holds the point and the point's
        reference coordinates in it (:meth:`_locate_curved_compiled`; with ``ELASTOCAP_NO_JIT``
        the numpy formulas of :meth:`_reference_coordinates` / :meth:`_curved_locate`).  With
        the straight cell's coordinates, as before, the values in the graded ring layers were
        off by up to 0.012 D even at the mesh's own dofs (a tip-edge midpoint lies in the
        straight cell of the second ring)."""
        out = np.full(x.shape[1], fill, dtype=float)
        if not self.mesh.affine and not _kern.DISABLED:
            cells, X = self._locate_curved_compiled(x)
            ok = cells >= 0
            if np.any(ok):
                phis = np.array([self.elem.lbasis(X[:, ok], i)[0] for i in range(self.edofs.shape[0])])
                out[ok] = np.sum(phis * S[self.edofs[:, cells[ok]]], axis=0)
            return out, ok
        nv = int(self.mesh.t.max()) + 1
        cells, bary = locate_points(self.mesh.doflocs[:, :nv], self.mesh.t, x)
        ok = cells >= 0
        if np.any(ok):
            X = bary[1:, ok]
            if not self.mesh.affine:
                c_ok = cells[ok]
                cur = self._curved_cells()[c_ok]  # straight cells: the coordinates are exact
                # the numpy formulas (ELASTOCAP_NO_JIT): the straight cell's coordinates refined
                Xs = X
                X = X.copy()
                X[:, cur] = self._reference_coordinates(c_ok[cur], X[:, cur], x[:, ok][:, cur])
                # a point outside its cell by 1e-4 (reference units) or less: the cell's
                # polynomial extended that far is as accurate as the neighbour's
                out_ = np.nonzero(_outside(X) > 1e-4)[0]
                if out_.size:
                    # across a curved side: the straight cell that holds the point is not
                    # the curved cell that does; try the nearby cells' maps
                    c2, X2 = self._curved_locate(x[:, ok][:, out_], c_ok[out_], X[:, out_])
                    far = _outside(X2) > 0.5  # no cell holds it: the straight-sided guess
                    c2[far], X2[:, far] = c_ok[out_][far], Xs[:, out_][:, far]
                    c_ok = c_ok.copy()
                    c_ok[out_], X[:, out_] = c2, X2
                cells = cells.copy()
                cells[ok] = c_ok
            phis = np.array([self.elem.lbasis(X, i)[0] for i in range(self.edofs.shape[0])])
            out[ok] = np.sum(phis * S[self.edofs[:, cells[ok]]], axis=0)
        return out, ok


