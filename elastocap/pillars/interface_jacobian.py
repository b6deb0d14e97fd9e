"""Jacobian of the tip forces of a converged pinned surface with respect to the tip
positions (and elevations), at fixed liquid volume: ``dF_i/dX_j`` and ``dF_i/dh_j``.

Derivation.  The discrete problem is the stationarity of the Lagrangian
``L(U, q) = A(S; x(q)) - p (V(S, h; x(q)) - V0)`` in ``U = (S_free, p)``, with the parameters
``q = (X, h)`` entering through the mesh ``x(q)`` (moved with the tips by the cutoffs
``chi_k``, :func:`elastocap.pillars.mesh.moved_mesh`) and the Dirichlet values ``S = h_k`` on
tip ``k``.  Its gradient ``R(U, q) = L_U = (r, -g)`` is the Newton residual (``r`` the weak
form on the free dofs, ``g = V - V0``), its Hessian ``J = L_UU = [[K, -b], [-b^T, 0]]`` the
bordered Jacobian, and the domain-integral force is ``F = -L_X`` (the derivative of the
discrete area at fixed volume under the mesh motion; :mod:`elastocap.pillars.interface`).
Along the solution branch ``R(U(q), q) = 0``, so ``U_q = -J^-1 R_q`` and

    dF/dq = F_q + F_U U_q = F_q + R_X^T J^-1 R_q          (F_U = -L_XU = -R_X^T)

with ``F_q`` the change of the force formula at fixed dofs.  ``R_q`` is local: moving tip
``k`` (or its elevation) changes the residual only on the cells where the motion (or the
Dirichlet value) acts.  Tips two lattice cells apart have disjoint such cells, so every
partial is taken for four groups of tips at once (the lattice colouring ``(i mod 2, j mod
2)``), by central differences of the cell loops restricted to the changed cells (exact
differences of the same arithmetic, no new mesh or basis).  ``J^-1`` costs one factorisation
of ``K`` at the solution (CHOLMOD or SuperLU, kept for the next warm solve) and one solve per
tip coordinate (blocks of right-hand sides).

``F_X`` includes every dependence of the solver's force on the tips: the cutoff of tip ``k``
moves with it, and its radii depend on the room to the nearest tip (:func:`cutoff_radii`), so
the force on a tip's neighbour changes with it at fixed dofs (a discretisation-level effect).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from . import _interface_kernels as _kern
from .interface_newton import _factor
from .mesh import CUTOFF_INNER, CUTOFF_OUTER, cutoff_radii, nearest_tip, tip_room

__all__ = ["force_jacobian"]


def _groups(array, n):
    """Tips whose partials can be taken together: the lattice colouring (i mod 2, j mod 2)
    (tips of one colour are two spacings apart), else one tip per group."""
    nx, ny = getattr(array, "nx", None), getattr(array, "ny", None)
    if nx is None or ny is None or int(nx) * int(ny) != n:
        return [np.array([k]) for k in range(n)]
    k = np.arange(n)
    i, j = k % int(nx), k // int(nx)
    col = (i % 2) + 2 * (j % 2)
    return [k[col == c] for c in range(4) if np.any(col == c)]


def _cutoff_at(array, centres, x, room):
    """Cutoff labels and values at points ``x`` for tips at ``centres`` with the rooms
    ``room`` (the formulas of :func:`cutoff_radii` and of
    :meth:`elastocap.pillars.interface_fe._Discretisation._cutoff_dofs`)."""
    rho = array.tip_radius
    inner, outer = rho + CUTOFF_INNER * (room - rho), rho + CUTOFF_OUTER * (room - rho)
    dist, k = nearest_tip(array, centres, x)
    s_ = np.clip((outer[k] - dist) / (outer[k] - inner[k]), 0.0, 1.0)
    chi = s_ * s_ * (3.0 - 2.0 * s_)
    label = np.where(dist < outer[k], k, -1)
    return (np.ascontiguousarray(label, dtype=np.int64),
            np.ascontiguousarray(np.where(label >= 0, chi, 0.0)))


def _room_gradient(array, c):
    """``d room_j / d c_m`` (n, n, 2) of :func:`tip_room`: half the distance to the nearest
    tip when that is smaller than the wall distances, else the wall's (a unit vector)."""
    n = len(c)
    room = tip_room(array, c)
    G = np.zeros((n, n, 2))
    nx, ny = getattr(array, "nx", np.inf), getattr(array, "ny", np.inf)
    if n > 1:
        from scipy.spatial import cKDTree

        dd, jj = cKDTree(c).query(c, k=2)
        d_tip, m = dd[:, 1], jj[:, 1]
    for j in range(n):
        walls = [(c[j, 0], (0, -1.0)), (nx - c[j, 0], (0, 1.0)), (c[j, 1], (1, -1.0)),
                 (ny - c[j, 1], (1, 1.0))]
        if n > 1 and 0.5 * d_tip[j] <= min(w for w, _ in walls):
            u = 0.5 * (c[m[j]] - c[j]) / d_tip[j]
            G[j, m[j]] += u
            G[j, j] -= u
        else:
            w, (a, sgn) = min(walls, key=lambda t: t[0])
            G[j, j, a] += -sgn  # d(c)/dc = 1 for the low walls, -1 for the high ones
    return room, G


def force_jacobian(sol, step: float = 1e-5, heights: bool = True, block: int = 32):
    """Jacobian of the tip forces of the converged solution ``sol`` (an
    :class:`elastocap.pillars.interface.InterfaceSolution`) at fixed volume.

    Returns ``(dF_dX, dF_dh)``: ``dF_dX[i, a, j, b] = dF_{i,a} / dX_{j,b}`` of shape
    ``(n, 2, n, 2)`` and ``dF_dh[i, a, j] = dF_{i,a} / dh_j`` of shape ``(n, 2, n)`` (``None``
    with ``heights=False``), for ``sol.forces`` with ``force_method='domain'`` (the default):
    the derivative of what :func:`solve_interface` returns when the tips move (the mesh moved
    with them, as a warm solve does) and their elevations change, the volume held.
    ``step``: central-difference step of the local partials (spacings; the partials are
    smooth cell sums, the error is ``O(step^2)``).  ``block``: right-hand sides per solve.

    Cost: one Jacobian assembly and factorisation at the solution (kept on ``sol``'s
    discretisation: the next warm solve's chord phase starts from it), ``3 n`` solves
    (``2 n`` without heights) in blocks, and 8 (12) cell passes over a quarter of the mesh.
    Needs the isoparametric P2 discretisation (every preset)."""
    disc = sol._disc
    if disc._ref is None:
        raise NotImplementedError("force_jacobian needs the isoparametric P2 discretisation "
                                  "(settings.element_order=2 with tip layers, every preset)")
    if disc.settings.force_method != "domain":
        raise NotImplementedError("force_jacobian differentiates the domain-integral forces "
                                  "(settings.force_method='domain')")
    array = sol.array
    n = array.n_pillars
    S = np.ascontiguousarray(sol.S, dtype=float)
    p = float(sol.pressure)
    N, free = disc.N, disc.free
    nfree = len(free)
    red = np.full(N, -1)
    red[free] = np.arange(nfree)
    _, Wq, dN = disc._ref
    dN = np.ascontiguousarray(dN, dtype=float)
    Wq = np.ascontiguousarray(Wq, dtype=float)
    gd = np.ascontiguousarray(disc.mesh.dofs.element_dofs, dtype=np.int64)  # == disc.edofs
    x0 = np.ascontiguousarray(disc.mesh.doflocs, dtype=float)
    c0 = np.asarray(disc.centres, dtype=float)
    room0, droom = _room_gradient(array, c0)
    label0, chi0 = _cutoff_at(array, c0, x0, room0)
    # the mesh motion (moved_mesh's arithmetic): node x moves by D[k] chi_k(x)
    inner, outer = cutoff_radii(array, c0)
    dist, kk = nearest_tip(array, c0, x0)
    s_ = np.clip((outer[kk] - dist) / (outer[kk] - inner[kk]), 0.0, 1.0)
    chim = np.where(dist < outer[kk], s_ * s_ * (3.0 - 2.0 * s_), 0.0)

    def cell_sums(cells, owner, G, dphi, dx, Sx, label, chi):
        """(residual on all dofs, per-cell int S, forces (len(G), n, 2)) of the cells
        ``cells``; the forces summed separately over the cells of each tip of ``G``
        (``owner``), so that a change of a neighbour's force in a cell straddling two
        supports is told to the tip that moved the cell."""
        ed = np.ascontiguousarray(disc.edofs[:, cells])
        phi = np.ascontiguousarray(disc.phi[:, cells])
        res = _kern.residual_full(dphi, dx, ed, Sx, N, False)
        bloc = np.einsum("ieq,eq->ie", phi, dx)
        res -= p * np.bincount(ed.ravel(), weights=bloc.ravel(), minlength=N)
        F = np.zeros((len(G), n, 2))
        for t, k in enumerate(G):
            m = owner == k
            if np.any(m):
                F[t], _ = _kern.forces_and_area(np.ascontiguousarray(dphi[:, :, m]), np.ascontiguousarray(phi[:, m]),
                                                np.ascontiguousarray(dx[m]), np.ascontiguousarray(ed[:, m]), Sx, p,
                                                label, chi, n)
        return res, np.einsum("ie,ie->e", bloc, Sx[ed]), F

    npar = 3 * n if heights else 2 * n
    rows, cols, vals = [], [], []
    Pp = np.zeros(npar)  # -dg/dq
    Fq = np.zeros((2 * n, npar))
    bt = np.bincount(disc.dof_tip[disc.dirichlet], weights=disc.bvec[disc.dirichlet], minlength=n)
    queue = list(_groups(array, n))
    while queue:
        G = queue.pop()
        inG = np.zeros(n, dtype=bool)
        inG[G] = True
        if len(G) > 1 and _shared_dofs(gd, (chim > 0.0) & inG[kk], kk, N):
            # tips of one colour close enough (strongly displaced) that a dof lies in cells
            # moved by two of them: their partials cannot be told apart, take them one by one
            queue.extend(np.array([k]) for k in G)
            continue
        for comp in range(3 if heights else 2):
            if comp < 2:  # the cells whose geometry moves with the group's tips
                act = (chim > 0.0) & inG[kk]
            else:  # the cells with a Dirichlet dof of the group's tips
                act = np.zeros(N, dtype=bool)
                act[disc.dirichlet[inG[disc.dof_tip[disc.dirichlet]]]] = True
            cells = np.nonzero(np.any(act[gd], axis=0))[0]
            owner = np.where(act[gd[:, cells]], kk[gd[:, cells]] if comp < 2
                             else disc.dof_tip[gd[:, cells]], -1).max(axis=0)
            gsub = np.ascontiguousarray(gd[:, cells])
            outs = []
            for sgn in (1.0, -1.0):
                if comp < 2:
                    D = np.zeros((n, 2))
                    D[G, comp] = sgn * step
                    x1 = x0 + D[kk].T * np.where(act, chim, 0.0)[None, :]
                    dphi, dx, _ = _kern.iso_geometry(x1, gsub, dN, Wq)
                    label, chi = _cutoff_at(array, c0 + D, x1, room0)  # radii: below
                    Sx = S
                else:
                    dphi, dx, _ = _kern.iso_geometry(x0, gsub, dN, Wq)
                    label, chi = label0, chi0
                    Sx = S.copy()
                    dh = np.zeros(n)
                    dh[G] = sgn * step
                    Sx[disc.dirichlet] += dh[disc.dof_tip[disc.dirichlet]]
                outs.append(cell_sums(cells, owner, G, dphi, dx, Sx, label, chi))
            (r1, v1, F1), (r2, v2, F2) = outs
            dr = (r1 - r2) / (2.0 * step)
            if comp == 2:
                # the residual is strongly nonlinear in the steep cells at the tip edges
                # (a central difference of step 1e-5 is off by ~1e-5 there): the exact
                # directional derivative along the group's Dirichlet values instead
                w = np.zeros(N)
                w[act] = 1.0
                dphi, dx = np.ascontiguousarray(disc.dphi[:, :, cells]), np.ascontiguousarray(disc.dx[cells])
                dr = _kern.jacobian_vector(dphi, dx, np.ascontiguousarray(disc.edofs[:, cells]), S, w, N)
            dF = (F1 - F2) / (2.0 * step)
            dv = np.bincount(owner, weights=(v1 - v2) / (2.0 * step), minlength=n) if cells.size \
                else np.zeros(n)
            col_of = (2 * np.arange(n) + comp) if comp < 2 else (2 * n + np.arange(n))
            # the residual's rows: to the group tip whose cells hold the dof
            own = np.full(N, -1)
            for i in range(gd.shape[0]):
                own[gd[i, cells]] = owner
            nz = np.nonzero((red >= 0) & (dr != 0.0) & (own >= 0))[0]
            rows.append(red[nz])
            cols.append(col_of[own[nz]])
            vals.append(dr[nz])
            if comp < 2:  # b . S of the moved cells (the tip discs translate rigidly)
                Pp[col_of[G]] = -dv[G]
            else:  # the Dirichlet values and the prism over the hole, per tip
                Pp[col_of[G]] = -(bt[G] + disc.hole_area[G])
            # the forces at fixed dofs (and fixed cutoff radii): on the group's tips
            # the forces at fixed dofs (and fixed cutoff radii), per moved tip: its own, and
            # a neighbour's where a moved cell also holds the neighbour's ramp dofs
            for t, k in enumerate(G):
                Fq[:, col_of[k]] += dF[t].reshape(2 * n)
    # the cutoff radii follow the rooms, which follow the tips: dF_j/droom_j (all tips at
    # once: tip j's force depends on its own radii only) times droom_j/dc_m
    ramp = np.nonzero(np.any(label0[gd] >= 0, axis=0))[0]
    dphi_r = np.ascontiguousarray(disc.dphi[:, :, ramp])
    dx_r = np.ascontiguousarray(disc.dx[ramp])
    eps_room = step
    Fr = []
    for sgn in (1.0, -1.0):
        label, chi = _cutoff_at(array, c0, x0, room0 + sgn * eps_room)
        Fr.append(cell_sums(ramp, np.zeros(ramp.size, dtype=np.int64), np.array([0]), dphi_r, dx_r,
                            S, label, chi)[2][0])
    dF_droom = (Fr[0] - Fr[1]) / (2.0 * eps_room)  # (n, 2)
    for j in range(n):
        for m in np.nonzero(np.any(droom[j] != 0.0, axis=1))[0]:
            for comp in range(2):
                Fq[2 * j:2 * j + 2, 2 * m + comp] += dF_droom[j] * droom[j, m, comp]
    Ps = sp.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                       shape=(nfree, npar))
    # a factorisation of the Jacobian at the solution (the chord's kept factor may be old)
    K = disc.jacobian(S)
    lu = _factor(K, disc.settings.ordering, disc)
    disc.lu, disc.lu_stale = lu, False
    b = disc.bvec[free]
    xb = lu.solve(b)
    beta = float(b @ xb)
    PKP = np.zeros((npar, npar))
    for s0 in range(0, npar, block):
        cs = slice(s0, min(npar, s0 + block))
        Y = lu.solve(Ps[:, cs].toarray())
        PKP[:, cs] = Ps.T @ Y
    z = Ps.T @ xb + Pp
    jac = Fq + (PKP - np.outer(z, z) / beta)[:2 * n]
    dF_dX = jac[:, :2 * n].reshape(n, 2, n, 2)
    dF_dh = jac[:, 2 * n:].reshape(n, 2, n) if heights else None
    return dF_dX, dF_dh


def _shared_dofs(gd, act, kk, N) -> bool:
    """Whether some dof lies in cells moved by two different tips (``act``: moving dofs,
    ``kk``: their tip)."""
    cells = np.nonzero(np.any(act[gd], axis=0))[0]
    if cells.size == 0:
        return False
    owner_max = np.where(act[gd[:, cells]], kk[gd[:, cells]], -1).max(axis=0)
    owner_min = np.where(act[gd[:, cells]], kk[gd[:, cells]], np.iinfo(np.int64).max).min(axis=0)
    if np.any(owner_min != owner_max):  # a cell moved by two tips
        return True
    lo = np.full(N, np.iinfo(np.int64).max)
    hi = np.full(N, -1)
    for i in range(gd.shape[0]):
        np.minimum.at(lo, gd[i, cells], owner_max)
        np.maximum.at(hi, gd[i, cells], owner_max)
    touched = hi >= 0
    return bool(np.any(lo[touched] != hi[touched]))
