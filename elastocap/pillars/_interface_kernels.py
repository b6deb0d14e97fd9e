"""Compiled cell loops of the interface discretisation (:mod:`elastocap.pillars.interface_fe`).

The residual, the Jacobian and the round-off bound of the Newton merit are sums over cells
and quadrature points of products of the basis gradients ``dphi`` (nb, 2, ne, nq) with the
surface gradient at that point.  Written as numpy ``einsum`` chains they make (nb, nb, ne)
and (nb, ne, nq) temporaries and read ``dphi`` several times: on the 14x14 default mesh
(90k P2 cells, 7 points) the Jacobian took 0.44 s and the residual 0.12 s, more than a
CHOLMOD solve.  These loops read every array once (per cell: gather, point loop, scatter)
and are the same arithmetic as the einsum formulas of the module (they agree to rounding;
``tests/pillars/test_interface_speed.py``).  Compiled with numba (a dependency of the
package; ``cache=True``: compiled once per machine and source version, a few seconds).
``ELASTOCAP_NO_JIT=1`` (as for the lamella kernels) uses the numpy implementations at the end
of this module instead (the einsum formulas; the same numbers to rounding, slower).
"""

from __future__ import annotations

import math
import os

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def _gradient(dphi, Se, e, q):
    """grad S at quadrature point ``q`` of cell ``e``, from the cell's values ``Se``."""
    gx = 0.0
    gy = 0.0
    for i in range(Se.size):
        gx += dphi[i, 0, e, q] * Se[i]
        gy += dphi[i, 1, e, q] * Se[i]
    return gx, gy


@njit(cache=True)
def jacobian_data(dphi, dx, edofs, S, slot, nnz):
    """Values of the Jacobian ``int grad u . M grad v`` with
    ``M = I/W - grad S grad S^T / W^3`` on the reduced CSR pattern: the local entry
    ``(i, j)`` of cell ``e`` is added to ``data[slot[i, j, e]]`` (``slot < 0``: a row or
    column of a tip dof, dropped)."""
    nb, _, ne, nq = dphi.shape
    data = np.zeros(nnz)
    Se = np.empty(nb)
    Kl = np.empty((nb, nb))
    for e in range(ne):
        for i in range(nb):
            Se[i] = S[edofs[i, e]]
        Kl[:, :] = 0.0
        for q in range(nq):
            gx, gy = _gradient(dphi, Se, e, q)
            W2 = 1.0 + gx * gx + gy * gy
            W = math.sqrt(W2)
            w1 = dx[e, q] / W
            w3 = dx[e, q] / (W * W2)
            mxx = w1 - gx * gx * w3
            mxy = -gx * gy * w3
            myy = w1 - gy * gy * w3
            for j in range(nb):
                a0 = dphi[j, 0, e, q]
                a1 = dphi[j, 1, e, q]
                b0 = mxx * a0 + mxy * a1
                b1 = mxy * a0 + myy * a1
                for i in range(j, nb):
                    Kl[i, j] += dphi[i, 0, e, q] * b0 + dphi[i, 1, e, q] * b1
        for j in range(nb):
            for i in range(j, nb):
                v = Kl[i, j]
                s = slot[i, j, e]
                if s >= 0:
                    data[s] += v
                if i != j:
                    s = slot[j, i, e]
                    if s >= 0:
                        data[s] += v
    return data


@njit(cache=True)
def residual_full(dphi, dx, edofs, S, N, linear):
    """``int grad v . grad S / W`` for every dof ``v`` (``linear``: ``W = 1``), length ``N``."""
    nb, _, ne, nq = dphi.shape
    r = np.zeros(N)
    Se = np.empty(nb)
    loc = np.empty(nb)
    for e in range(ne):
        for i in range(nb):
            Se[i] = S[edofs[i, e]]
            loc[i] = 0.0
        for q in range(nq):
            gx, gy = _gradient(dphi, Se, e, q)
            f = dx[e, q]
            if not linear:
                f = f / math.sqrt(1.0 + gx * gx + gy * gy)
            gx *= f
            gy *= f
            for i in range(nb):
                loc[i] += dphi[i, 0, e, q] * gx + dphi[i, 1, e, q] * gy
        for i in range(nb):
            r[edofs[i, e]] += loc[i]
    return r


@njit(cache=True)
def jacobian_vector(dphi, dx, edofs, S, w, N):
    """The residual's derivative at ``S`` in the direction ``w`` (every dof), length ``N``:
    ``int grad v . M grad w`` with ``M = I/W - grad S grad S^T / W^3`` (the Jacobian of
    :func:`jacobian_data` times ``w``, on all rows and columns)."""
    nb, _, ne, nq = dphi.shape
    r = np.zeros(N)
    Se = np.empty(nb)
    we = np.empty(nb)
    loc = np.empty(nb)
    for e in range(ne):
        for i in range(nb):
            Se[i] = S[edofs[i, e]]
            we[i] = w[edofs[i, e]]
            loc[i] = 0.0
        for q in range(nq):
            gx, gy = _gradient(dphi, Se, e, q)
            ux, uy = _gradient(dphi, we, e, q)
            W2 = 1.0 + gx * gx + gy * gy
            W = math.sqrt(W2)
            gu = (gx * ux + gy * uy) / (W * W2)
            ax = (ux / W - gu * gx) * dx[e, q]
            ay = (uy / W - gu * gy) * dx[e, q]
            for i in range(nb):
                loc[i] += dphi[i, 0, e, q] * ax + dphi[i, 1, e, q] * ay
        for i in range(nb):
            r[edofs[i, e]] += loc[i]
    return r


@njit(cache=True)
def residual_abs_full(dphi, dx, edofs, S, N):
    """The residual's sums taken over absolute values (:meth:`merit_floor`): per dof
    ``sum |dphi_i| (sum_j |dphi_j| |S_j|) dx`` (componentwise), length ``N``."""
    nb, _, ne, nq = dphi.shape
    r = np.zeros(N)
    Se = np.empty(nb)
    loc = np.empty(nb)
    for e in range(ne):
        for i in range(nb):
            Se[i] = abs(S[edofs[i, e]])
            loc[i] = 0.0
        for q in range(nq):
            gx = 0.0
            gy = 0.0
            for i in range(nb):
                gx += abs(dphi[i, 0, e, q]) * Se[i]
                gy += abs(dphi[i, 1, e, q]) * Se[i]
            gx *= dx[e, q]
            gy *= dx[e, q]
            for i in range(nb):
                loc[i] += abs(dphi[i, 0, e, q]) * gx + abs(dphi[i, 1, e, q]) * gy
        for i in range(nb):
            r[edofs[i, e]] += loc[i]
    return r


@njit(cache=True)
def iso_geometry(doflocs, gdofs, dN, W):
    """Gradients ``dphi`` (nb, 2, ne, nq) and weights ``dx`` (ne, nq) of the isoparametric
    element map on every cell (geometry dofs ``gdofs`` (nb, ne), reference gradients ``dN``
    (nb, 2, nq), weights ``W`` (nq,)): ``J = dx/dX``, ``grad phi_i = J^-T dN_i``,
    ``dx = |det J| W`` -- :func:`elastocap.pillars.interface_fe._iso_geometry` cell by cell.
    Returns ``(dphi, dx, ok)``; ``ok`` is False if a cell has a zero determinant."""
    nb, ne = gdofs.shape
    nq = dN.shape[2]
    dphi = np.empty((nb, 2, ne, nq))
    dx = np.empty((ne, nq))
    ok = True
    for e in range(ne):
        for q in range(nq):
            j00 = 0.0
            j01 = 0.0
            j10 = 0.0
            j11 = 0.0
            for i in range(nb):
                xa = doflocs[0, gdofs[i, e]]
                xb = doflocs[1, gdofs[i, e]]
                j00 += xa * dN[i, 0, q]
                j01 += xa * dN[i, 1, q]
                j10 += xb * dN[i, 0, q]
                j11 += xb * dN[i, 1, q]
            det = j00 * j11 - j01 * j10
            if det == 0.0:
                ok = False
                det = 1.0
            i00 = j11 / det
            i01 = -j01 / det
            i10 = -j10 / det
            i11 = j00 / det
            # grad phi_k (component j) = sum_i inv[i, j] dN[k, i]
            for k in range(nb):
                dphi[k, 0, e, q] = i00 * dN[k, 0, q] + i10 * dN[k, 1, q]
                dphi[k, 1, e, q] = i01 * dN[k, 0, q] + i11 * dN[k, 1, q]
            dx[e, q] = abs(det) * W[q]
    return dphi, dx, ok


@njit(cache=True)
def lattice_nearest(x, c, nx, ny):
    """Nearest of the tips ``c`` (n, 2) among the 3x3 lattice cells around each point of
    ``x`` (2, m) (tip ``k = j nx + i`` belongs to cell ``(i, j)``): the candidates and the
    arithmetic of :func:`elastocap.pillars.mesh.nearest_tip`'s numpy passes (the same
    squared distances, the first of equal ones in the same order).  Returns ``(dist, k)``."""
    m = x.shape[1]
    dist = np.empty(m)
    kbest = np.zeros(m, dtype=np.int64)
    for a in range(m):
        px = x[0, a]
        py = x[1, a]
        ix = min(max(int(math.floor(px)), 0), nx - 1)
        iy = min(max(int(math.floor(py)), 0), ny - 1)
        best = np.inf
        kb = 0
        for dj in range(-1, 2):
            jj = iy + dj
            if jj < 0 or jj >= ny:
                continue
            for di in range(-1, 2):
                ii = ix + di
                if ii < 0 or ii >= nx:
                    continue
                kk = jj * nx + ii
                ddx = px - c[kk, 0]
                ddy = py - c[kk, 1]
                d2 = ddx * ddx + ddy * ddy
                if d2 < best:
                    best = d2
                    kb = kk
        dist[a] = math.sqrt(best)
        kbest[a] = kb
    return dist, kbest


@njit(cache=True)
def forces_and_area(dphi, phi, dx, edofs, S, p, label, chi, n):
    """One pass over the cells: the interface area ``int W`` and the domain-integral tip
    forces ``F_k = - int [(W - p S) grad chi_k - (grad S . grad chi_k) grad S / W]``, with
    ``chi_k`` the FE interpolant of the cutoff (values ``chi`` at the dofs, ``label`` the
    tip whose support holds the dof, -1 outside every support).  A cell contributes to tip
    ``k`` when its dofs of tip ``k`` do not all carry the same ``chi`` (the other dofs count
    as 0): :meth:`elastocap.pillars.interface_fe._Discretisation.domain_forces_numpy`,
    cell by cell.  Returns ``(F (n, 2), area)``."""
    nb, _, ne, nq = dphi.shape
    F = np.zeros((n, 2))
    area = 0.0
    Se = np.empty(nb)
    ce = np.empty(nb)
    labs = np.empty(nb, dtype=np.int64)
    for e in range(ne):
        nl = 0
        for i in range(nb):
            Se[i] = S[edofs[i, e]]
            lab = label[edofs[i, e]]
            if lab >= 0:
                seen = False
                for t in range(nl):
                    if labs[t] == lab:
                        seen = True
                if not seen:
                    labs[nl] = lab
                    nl += 1
        for q in range(nq):
            gx, gy = _gradient(dphi, Se, e, q)
            area += math.sqrt(1.0 + gx * gx + gy * gy) * dx[e, q]
        for t in range(nl):
            k = labs[t]
            const = True
            for i in range(nb):
                ce[i] = chi[edofs[i, e]] if label[edofs[i, e]] == k else 0.0
                if ce[i] != ce[0]:
                    const = False
            if const:
                continue
            fx = 0.0
            fy = 0.0
            for q in range(nq):
                gx, gy = _gradient(dphi, Se, e, q)
                cx, cy = _gradient(dphi, ce, e, q)
                W = math.sqrt(1.0 + gx * gx + gy * gy)
                sq = 0.0
                for i in range(nb):
                    sq += phi[i, e, q] * Se[i]
                a = W - p * sq
                gc = (gx * cx + gy * cy) / W
                fx += (a * cx - gc * gx) * dx[e, q]
                fy += (a * cy - gc * gy) * dx[e, q]
            F[k, 0] -= fx
            F[k, 1] -= fy
    return F, area


@njit(cache=True, inline="always")
def _p2_map(P, X0, X1):
    """The P2 element map at reference point (X0, X1) of a cell with geometry nodes ``P``
    (2, 6) (scikit-fem's ``ElementTriP2`` numbering: vertices, then edges 0-1, 1-2, 0-2):
    ``(Fx, Fy, J00, J01, J10, J11)``."""
    x, y = X0, X1
    ph = (1.0 - 3.0 * x - 3.0 * y + 2.0 * x * x + 4.0 * x * y + 2.0 * y * y,
          2.0 * x * x - x, 2.0 * y * y - y, 4.0 * x - 4.0 * x * x - 4.0 * x * y,
          4.0 * x * y, 4.0 * y - 4.0 * x * y - 4.0 * y * y)
    gx = (-3.0 + 4.0 * x + 4.0 * y, 4.0 * x - 1.0, 0.0, 4.0 - 8.0 * x - 4.0 * y, 4.0 * y, -4.0 * y)
    gy = (-3.0 + 4.0 * x + 4.0 * y, 0.0, 4.0 * y - 1.0, -4.0 * x, 4.0 * x, 4.0 - 4.0 * x - 8.0 * y)
    Fx = Fy = J00 = J01 = J10 = J11 = 0.0
    for i in range(6):
        Fx += P[0, i] * ph[i]
        Fy += P[1, i] * ph[i]
        J00 += P[0, i] * gx[i]
        J01 += P[0, i] * gy[i]
        J10 += P[1, i] * gx[i]
        J11 += P[1, i] * gy[i]
    return Fx, Fy, J00, J01, J10, J11


@njit(cache=True)
def p2_locate(doflocs, gdofs, tri, cand, x, iterations, curved):
    """For each point ``x[:, m]`` and its candidate cells ``cand[m, :]``: the candidate whose
    curved (isoparametric P2) map holds the point best and the point's reference coordinates
    there, by Newton on the map from the straight-sided cell's coordinates (``iterations``
    steps; none in the cells not flagged ``curved``, whose map is affine).  Returns ``(cells, X (2, m), outside)`` with ``outside`` minus the smallest
    barycentric coordinate (<= 0 inside; ``inf`` where no Newton step sequence stayed finite)."""
    m = x.shape[1]
    k = cand.shape[1]
    cells = np.empty(m, dtype=np.int64)
    Xo = np.zeros((2, m))
    outside = np.full(m, np.inf)
    P = np.empty((2, 6))
    for j in range(m):
        px, py = x[0, j], x[1, j]
        for c in range(k):
            e = cand[j, c]
            if e < 0:
                continue
            for i in range(6):
                P[0, i] = doflocs[0, gdofs[i, e]]
                P[1, i] = doflocs[1, gdofs[i, e]]
            a0, a1 = doflocs[0, tri[0, e]], doflocs[1, tri[0, e]]
            v0x, v0y = doflocs[0, tri[1, e]] - a0, doflocs[1, tri[1, e]] - a1
            v1x, v1y = doflocs[0, tri[2, e]] - a0, doflocs[1, tri[2, e]] - a1
            det = v0x * v1y - v0y * v1x
            if det == 0.0:
                continue
            X0 = ((px - a0) * v1y - (py - a1) * v1x) / det
            X1 = (v0x * (py - a1) - v0y * (px - a0)) / det
            for _ in range(iterations if curved[e] else 0):
                Fx, Fy, J00, J01, J10, J11 = _p2_map(P, X0, X1)
                d = J00 * J11 - J01 * J10
                if d == 0.0:
                    X0 = np.inf
                    break
                rx, ry = px - Fx, py - Fy
                X0, X1 = X0 + (J11 * rx - J01 * ry) / d, X1 + (-J10 * rx + J00 * ry) / d
            if not (np.isfinite(X0) and np.isfinite(X1)):
                continue
            o = -min(min(X0, X1), 1.0 - X0 - X1)
            if o < outside[j]:
                outside[j] = o
                cells[j] = e
                Xo[0, j] = X0
                Xo[1, j] = X1
    return cells, Xo, outside


# -- numpy reference implementations (the einsum formulas the loops replace) ---------------
# Used when ELASTOCAP_NO_JIT is set (as for the lamella kernels); the same numbers to rounding.

def jacobian_data_numpy(dphi, dx, edofs, S, slot, nnz):
    g = np.einsum("ikeq,ie->keq", dphi, S[edofs])
    W2 = 1.0 + np.sum(g * g, axis=0)
    W = np.sqrt(W2)
    w1 = dx / W
    w3 = dx / (W * W2)
    mxx = w1 - g[0] * g[0] * w3
    mxy = -g[0] * g[1] * w3
    myy = w1 - g[1] * g[1] * w3
    d0, d1 = dphi[:, 0], dphi[:, 1]
    K = (np.einsum("ieq,jeq->ije", d0, mxx[None] * d0 + mxy[None] * d1)
         + np.einsum("ieq,jeq->ije", d1, mxy[None] * d0 + myy[None] * d1))
    keep = slot >= 0
    return np.bincount(slot[keep], weights=K[keep], minlength=nnz)


def residual_full_numpy(dphi, dx, edofs, S, N, linear):
    g = np.einsum("ikeq,ie->keq", dphi, S[edofs])
    W = 1.0 if linear else np.sqrt(1.0 + np.sum(g * g, axis=0))
    loc = np.einsum("ikeq,keq->ie", dphi, g * (dx / W)[None])
    return np.bincount(edofs.ravel(), weights=loc.ravel(), minlength=N)


def residual_abs_full_numpy(dphi, dx, edofs, S, N):
    gabs = np.einsum("ikeq,ie->keq", np.abs(dphi), np.abs(S[edofs]))
    loc = np.einsum("ikeq,keq->ie", np.abs(dphi), gabs * dx[None])
    return np.bincount(edofs.ravel(), weights=loc.ravel(), minlength=N)


def iso_geometry_numpy(doflocs, gdofs, dN, W):
    xe = doflocs[:, gdofs]  # (2, nb, ne)
    J = np.einsum("aic,ibq->abcq", xe, dN)
    det = J[0, 0] * J[1, 1] - J[0, 1] * J[1, 0]
    ok = bool(np.all(det != 0.0))
    det = np.where(det == 0.0, 1.0, det)
    inv = np.empty_like(J)
    inv[0, 0], inv[0, 1] = J[1, 1] / det, -J[0, 1] / det
    inv[1, 0], inv[1, 1] = -J[1, 0] / det, J[0, 0] / det
    dphi = np.einsum("ijcq,kiq->kjcq", inv, dN)
    return dphi, np.abs(det) * W[None, :], ok


def lattice_nearest_numpy(x, c, nx, ny):
    ix = np.clip(np.floor(x[0]).astype(np.int64), 0, nx - 1)
    iy = np.clip(np.floor(x[1]).astype(np.int64), 0, ny - 1)
    best = np.full(x.shape[1], np.inf)
    kbest = np.zeros(x.shape[1], dtype=np.int64)
    for dj in (-1, 0, 1):
        jj = iy + dj
        okj = (jj >= 0) & (jj < ny)
        for di in (-1, 0, 1):
            ii = ix + di
            ok = okj & (ii >= 0) & (ii < nx)
            kk = np.where(ok, jj * nx + ii, 0)
            d2 = (x[0] - c[kk, 0]) ** 2 + (x[1] - c[kk, 1]) ** 2
            better = ok & (d2 < best)
            best = np.where(better, d2, best)
            kbest = np.where(better, kk, kbest)
    return np.sqrt(best), kbest


#: the compiled loops, whatever ELASTOCAP_NO_JIT says (tests compare the two)
COMPILED = {"jacobian_data": jacobian_data, "residual_full": residual_full,
            "residual_abs_full": residual_abs_full, "iso_geometry": iso_geometry,
            "lattice_nearest": lattice_nearest}
NUMPY = {"jacobian_data": jacobian_data_numpy, "residual_full": residual_full_numpy,
         "residual_abs_full": residual_abs_full_numpy, "iso_geometry": iso_geometry_numpy,
         "lattice_nearest": lattice_nearest_numpy}

#: ELASTOCAP_NO_JIT set to anything but ""/"0": the numpy implementations are used
DISABLED = os.environ.get("ELASTOCAP_NO_JIT", "").strip() not in ("", "0")
if DISABLED:
    jacobian_data = jacobian_data_numpy  # noqa: F811
    residual_full = residual_full_numpy  # noqa: F811
    residual_abs_full = residual_abs_full_numpy  # noqa: F811
    iso_geometry = iso_geometry_numpy  # noqa: F811
    lattice_nearest = lattice_nearest_numpy  # noqa: F811
    # forces_and_area: interface_fe uses its numpy formulas; force_jacobian the compiled loops
