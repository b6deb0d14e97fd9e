r"""Contact of the tips of neighbouring plates: a unilateral constraint on the overdamped array.

Units as in :mod:`elastocap.lamellae.dynamics` (lengths ``L``, moments ``sigma L``, forces per
unit depth ``sigma``, time ``tau_m``).

Geometry (rigid plates of zero thickness on hinges; the paper neglects the deformation of the
cross-section).  Cell ``n`` lies between plate ``A = n`` (hinge at ``x = 0`` in the cell's frame)
and plate ``B = n+1`` (hinge at ``x = d``), with unit directions ``u_A = (cos t_A, sin t_A)``,
``u_B = (cos t_B, sin t_B)`` and tips ``P_A = u_A``, ``P_B = (d, 0) + u_B``.  The signed distance of
tip A from the line of plate B, positive on the cell's side (normal ``(-sin t_B, cos t_B)``),
and the position of its foot along plate B are

    g_A = (P_A - (d, 0)) . (-sin t_B, cos t_B) = d sin t_B + sin(t_A - t_B)
    s_A = (P_A - (d, 0)) . u_B                  = cos(t_A - t_B) - d cos t_B

and for tip B against plate A (normal ``(sin t_A, -cos t_A)``)

    g_B = P_B . (sin t_A, -cos t_A) = d sin t_A + sin(t_A - t_B)
    s_B = P_B . u_A                 = cos(t_A - t_B) + d cos t_A .

(Vertical plates: ``g_A = g_B = d``; a symmetric dimer ``t_A = pi/2 - phi``, ``t_B = pi/2 + phi``:
``g = cos(phi) (d - 2 sin phi)``, zero with both feet at the tips, ``s = 1``, when
``sin phi = d/2``.)  The tip that touches is the one whose foot is lower on the other plate
(``side = 0``: tip A on plate B if ``s_A <= s_B``, else ``side = 1``); the contact is the
constraint ``c_n(theta) = g_side - g_0 >= 0`` with the contact distance ``g_0`` (``solver.contact_gap``:
the plates touch at a distance small against every other length, where the meniscus between the
tips still exists).

Mechanics.  A normal force ``F_n`` (per unit depth, units sigma; ``F > 0`` pushes apart) at the
contact does the virtual work ``F_n dc_n``, so it exerts the moments ``F_n dc_n/dtheta`` on the
two plates.  In units of tau_m (Eq. 1storder, :mod:`elastocap.lamellae.eom`):

    dtheta/dt = u(theta, V) + G^T lambda,   G = dc/dtheta (one row per contact),  F = k_b lambda

with the free rate ``u``.  Signorini conditions (unilateral contact): ``c >= 0``, ``F >= -F_po``
(``F_po`` the pull-off force of adhesion, 0 without; :func:`pull_off_force`), ``(F + F_po) c = 0``;
at the level of velocities, on the active set ``dc/dt = 0`` (stabilised: ``dc/dt = -c/tau_c``,
Baumgarte), i.e. ``(G G^T) lambda = -(G u + c/tau_c)``: ``theta`` moves with the projection of the
free rate on the tangent space of the active constraints (the sweeping process of an
overdamped system).  The active set changes only at located events: a contact opens when
``F`` would drop below ``-F_po`` (the driver bisects on the dense output), and a new one closes
when a tip gap reaches ``g_0``.

Energy.  With ``E = k_b/2 sum (theta - pi/2)^2 + sum E_cell`` and ``u = -grad E / k_b``,
``dE/dt = grad E . dtheta/dt = -k_b |dtheta/dt|^2 + k_b lambda . (G dtheta/dt)``, and
``G dtheta/dt = -c/tau_c = 0`` on the constraint: the energy decreases at fixed volumes with
contact as without (tested).
"""

from __future__ import annotations

import numpy as np

#: Baumgarte relaxation time of the constraint residual (tau_m); only drift from the located
#: contact state (of order the event tolerance) is relaxed by it
TAU_C = 1e-2


def face_gaps(theta_l, theta_r, d):
    """(g_A, s_A, g_B, s_B) of the module docstring for cells between plates theta_l, theta_r."""
    tl, tr = np.asarray(theta_l, float), np.asarray(theta_r, float)
    sd, cd = np.sin(tl - tr), np.cos(tl - tr)
    return d * np.sin(tr) + sd, cd - d * np.cos(tr), d * np.sin(tl) + sd, cd + d * np.cos(tl)


def contact_side(theta_l, theta_r, d):
    """0 where tip A (left plate) meets plate B, 1 where tip B meets plate A (the lower foot)."""
    _, sA, _, sB = face_gaps(theta_l, theta_r, d)
    return np.where(sA <= sB, 0, 1).astype(np.int8)


def constraint(theta, d, cells, side):
    """Per active contact: (c = g_side, dc/dtheta_left, dc/dtheta_right, foot position s_side)."""
    n = theta.shape[-1]
    tl, tr = theta[cells], theta[(cells + 1) % n]
    sd, cd = np.sin(tl - tr), np.cos(tl - tr)
    a = side == 0
    g = np.where(a, d * np.sin(tr), d * np.sin(tl)) + sd
    s = np.where(a, cd - d * np.cos(tr), cd + d * np.cos(tl))
    dgl = np.where(a, cd, d * np.cos(tl) + cd)
    dgr = np.where(a, d * np.cos(tr) - cd, -cd)
    return g, dgl, dgr, s


class ContactSet:
    """The active contacts of an array of ``n`` plates: cells, sides, contact distance ``g0``.

    Cells are kept sorted.  Methods project free rates and Jacobians on the tangent space of
    the active constraints (module docstring); all vectorised over contacts, the small linear
    systems ``G G^T`` being block diagonal over clusters of consecutive contact cells (a bundle),
    solved as one sparse system.
    """

    def __init__(self, n: int, d: float, g0: float, cells=None, side=None, tau_c: float = TAU_C):
        self.n, self.d, self.g0, self.tau_c = int(n), float(d), float(g0), float(tau_c)
        cells = np.zeros(0, np.intp) if cells is None else np.asarray(cells, np.intp)
        side = np.zeros(cells.size, np.int8) if side is None else np.asarray(side, np.int8)
        order = np.argsort(cells)
        self.cells, self.side = cells[order], side[order]

    # -- bookkeeping ---------------------------------------------------------------------
    def __len__(self):
        return int(self.cells.size)

    def mask(self) -> np.ndarray:
        m = np.zeros(self.n, bool)
        m[self.cells] = True
        return m

    def copy(self) -> "ContactSet":
        return ContactSet(self.n, self.d, self.g0, self.cells.copy(), self.side.copy(), self.tau_c)

    def add(self, cells, theta) -> "ContactSet":
        cells = np.asarray(cells, np.intp)
        side = contact_side(theta[cells], theta[(cells + 1) % self.n], self.d)
        keep = ~np.isin(cells, self.cells)
        return ContactSet(self.n, self.d, self.g0, np.concatenate([self.cells, cells[keep]]),
                          np.concatenate([self.side, side[keep]]), self.tau_c)

    def remove(self, cells) -> "ContactSet":
        keep = ~np.isin(self.cells, np.asarray(cells, np.intp))
        return ContactSet(self.n, self.d, self.g0, self.cells[keep], self.side[keep], self.tau_c)

    # -- linear algebra -----------------------------------------------------------------
    def _G(self, theta):
        import scipy.sparse as sp

        m = len(self)
        c, dgl, dgr, s = constraint(theta, self.d, self.cells, self.side)
        rows = np.concatenate([np.arange(m), np.arange(m)])
        cols = np.concatenate([self.cells, (self.cells + 1) % self.n])
        G = sp.csr_matrix((np.concatenate([dgl, dgr]), (rows, cols)), shape=(m, self.n))
        return G, c, s

    def multipliers(self, theta, u, stabilised: bool = True):
        """(lambda, G, c, foot s) with ``(G G^T) lambda = -(G u + (c - g0)/tau_c)``; without the
        Baumgarte term (``stabilised=False``) lambda is the force that holds ``dc/dt = 0``, the
        one the opening rule compares with the pull-off force."""
        import scipy.sparse.linalg as spl

        G, c, s = self._G(theta)
        A = (G @ G.T).tocsc()
        r = G @ u + ((c - self.g0) / self.tau_c if stabilised else 0.0)
        lam = -spl.spsolve(A, r) if len(self) > 1 else -r / A.toarray().ravel()
        return np.atleast_1d(lam), G, c, s

    def project_rates(self, theta, u):
        """(constrained dtheta/dt, lambda): ``u + G^T lambda``."""
        if not len(self):
            return u, np.zeros(0)
        lam, G, _, _ = self.multipliers(theta, u)
        return u + G.T @ lam, lam

    def constraint_hessian(self, theta, lam):
        """sum_c lambda_c d^2 c_c / dtheta^2 (sparse N x N): the moments of the contact forces
        change with the tilts at fixed force."""
        import scipy.sparse as sp

        n = self.n
        tl, tr = theta[self.cells], theta[(self.cells + 1) % n]
        sd = np.sin(tl - tr)
        a = self.side == 0
        hll = np.where(a, -sd, -self.d * np.sin(tl) - sd)
        hrr = np.where(a, -self.d * np.sin(tr) - sd, -sd)
        hlr = sd
        i, j = self.cells, (self.cells + 1) % n
        rows = np.concatenate([i, j, i, j])
        cols = np.concatenate([i, j, j, i])
        vals = np.concatenate([lam * hll, lam * hrr, lam * hlr, lam * hlr])
        return sp.csr_matrix((vals, (rows, cols)), shape=(n, n))

    def project_jacobian(self, theta, J, n_theta: int, u=None):
        """Jacobian of the constrained rates.  ``J``: sparse (2N x 2N) free Jacobian; rows of
        theta get ``P (J + lambda H) - G^T (G G^T)^-1 G / tau_c`` (P the projector on the
        tangent space, H the constraint Hessians, included when the free rates ``u`` are given;
        the derivative of P itself is neglected: the Jacobian only steers the Newton iteration)."""
        import scipy.sparse as sp
        import scipy.sparse.linalg as spl

        if not len(self):
            return J
        G, _, _ = self._G(theta)
        A = (G @ G.T).tocsc()
        J = sp.csr_matrix(J)
        Jt = J[:n_theta]
        if u is not None:
            lam, _, _, _ = self.multipliers(theta, u)
            H = self.constraint_hessian(theta, lam)
            Jt = Jt + sp.hstack([H, sp.csr_matrix((n_theta, J.shape[1] - n_theta))]).tocsr()
        GJ = (G @ Jt).tocsc()
        Ainv = spl.inv(A) if len(self) > 1 else sp.csc_matrix(1.0 / A.toarray())
        Ainv = sp.csr_matrix(Ainv)
        corr = G.T @ (Ainv @ GJ)
        stab = G.T @ (Ainv @ G) / self.tau_c
        stab = sp.hstack([stab, sp.csr_matrix((n_theta, J.shape[1] - n_theta))])
        top = Jt - corr - stab
        return sp.vstack([top, J[n_theta:]]).tocsc()


def contact_bundles(contact_mask) -> np.ndarray:
    """Per plate, the size of its bundle by contact (maximal periodic runs of contacting cells
    link their plates); 1 for a plate in no contact.  ``contact_mask``: (..., N) per cell."""
    c = np.asarray(contact_mask, bool)
    shape = c.shape
    c2 = c.reshape(-1, shape[-1])
    out = np.ones(c2.shape, np.int32)
    n = shape[-1]
    for r in range(c2.shape[0]):  # per output frame (outputs only); the run search is vectorised
        row = c2[r]
        if not row.any():
            continue
        if row.all():
            out[r] = n
            continue
        start = int(np.flatnonzero(~row)[0]) + 1  # a break in the links: unroll the ring there
        links = np.roll(row, -start)
        labels = np.concatenate([[0], np.cumsum(~links[:-1])])  # plate k+start and k+1+start linked
        sizes = np.bincount(labels)
        out[r] = np.roll(sizes[labels], start)
    return out.reshape(shape)


def pull_off_force(work_of_adhesion, E_star, radius):
    r"""Pull-off force per unit depth of a cylinder (the rounded tip edge, radius R) on a flat
    face, JKR line contact under load control:

        F_po / length = (3/4) (4 pi E* w^2 R)^(1/3)

    Derivation: the load per unit length of a 2D adhesive (JKR) contact of half-width ``a`` is
    the Hertz line load minus the flat-punch load whose edge stress intensity
    ``K = sqrt(2 E* w)`` satisfies Griffith's balance ``K^2 / (2 E*) = w``:
    ``P(a) = pi E* a^2 / (4R) - sqrt(2 pi E* w a)`` (Barquins 1988, J. Adhesion 26:1;
    Chaudhury, Weaver, Hui & Kramer 1996, J. Appl. Phys. 80:30, Eq. for the cylinder; Hertz line
    load: Johnson 1985, Contact Mechanics, Sec. 4.3).  Under load control the contact is lost
    where ``dP/da = 0``: ``a^3 = 2 w R^2 / (pi E*)``, giving ``P = -(3/4) pi E* a^2 / R`` and the
    formula above.  Any consistent units (SI: N/m for J/m^2, Pa, m).
    """
    return 0.75 * np.cbrt(4.0 * np.pi * np.asarray(E_star, float) * np.asarray(work_of_adhesion, float) ** 2
                          * np.asarray(radius, float))
