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

from typing import NamedTuple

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

    def __init__(self, n: int, d: float, g0: float, cells=None, side=None, tau_c: float = TAU_C, closed=None,
                 shift=None, foot=None):
        self.n, self.d, self.g0, self.tau_c = int(n), float(d), float(g0), float(tau_c)
        cells = np.zeros(0, np.intp) if cells is None else np.asarray(cells, np.intp)
        side = np.zeros(cells.size, np.int8) if side is None else np.asarray(side, np.int8)
        closed = np.zeros(cells.size, bool) if closed is None else np.asarray(closed, bool)
        shift = np.zeros(cells.size) if shift is None else np.asarray(shift, float)
        foot = np.zeros(cells.size, bool) if foot is None else np.asarray(foot, bool)
        order = np.argsort(cells)
        #: closed: the contact seals liquid below it (a pinned meniscus closed between the tips;
        #: :func:`closed_cell`), else the cell's meniscus stays below the contact or it is dry
        self.cells, self.side, self.closed = cells[order], side[order], closed[order]
        #: per contact, the volume shift of a closed cell (:class:`Closed`)
        self.shift = shift[order]
        #: per contact, a closed cell sealed over a meniscus slid down the face the tip rests on
        #: (:data:`FOOT`): that face is wet up to the foot only
        self.foot = foot[order] & self.closed

    # -- bookkeeping ---------------------------------------------------------------------
    def __len__(self):
        return int(self.cells.size)

    def mask(self) -> np.ndarray:
        m = np.zeros(self.n, bool)
        m[self.cells] = True
        return m

    def copy(self) -> "ContactSet":
        return ContactSet(self.n, self.d, self.g0, self.cells.copy(), self.side.copy(), self.tau_c,
                          self.closed.copy(), self.shift.copy(), self.foot.copy())

    def add(self, cells, theta, closed=None, shift=None, foot=None) -> "ContactSet":
        """New contacts at ``cells`` (their side from the tilts); ``closed``: per new cell, the
        contact closes the cell over its liquid, with the volume ``shift`` (:class:`Closed`);
        ``foot``: the closed cell is wet up to the foot only (:data:`FOOT`)."""
        cells = np.asarray(cells, np.intp)
        side = contact_side(theta[cells], theta[(cells + 1) % self.n], self.d)
        closed = np.zeros(cells.size, bool) if closed is None else np.broadcast_to(np.asarray(closed, bool),
                                                                                    cells.shape)
        shift = np.zeros(cells.size) if shift is None else np.broadcast_to(np.asarray(shift, float), cells.shape)
        foot = np.zeros(cells.size, bool) if foot is None else np.broadcast_to(np.asarray(foot, bool), cells.shape)
        keep = ~np.isin(cells, self.cells)
        return ContactSet(self.n, self.d, self.g0, np.concatenate([self.cells, cells[keep]]),
                          np.concatenate([self.side, side[keep]]), self.tau_c,
                          np.concatenate([self.closed, closed[keep]]), np.concatenate([self.shift, shift[keep]]),
                          np.concatenate([self.foot, foot[keep]]))

    def remove(self, cells) -> "ContactSet":
        keep = ~np.isin(self.cells, np.asarray(cells, np.intp))
        return ContactSet(self.n, self.d, self.g0, self.cells[keep], self.side[keep], self.tau_c, self.closed[keep],
                          self.shift[keep], self.foot[keep])

    def switch_side(self, cells, theta) -> "ContactSet":
        """The same contacts (closed or not, same shift) at ``cells``, with the side the tilts give now."""
        cells = np.sort(np.asarray(cells, np.intp))
        sel = np.isin(self.cells, cells)
        return self.remove(cells).add(self.cells[sel], theta, self.closed[sel], self.shift[sel], self.foot[sel])

    def closed_sides(self) -> "Closed":
        """The closed cells of the array (:class:`Closed`)."""
        side = np.full(self.n, -1, np.int8)
        shift = np.zeros(self.n)
        side[self.cells[self.closed]] = self.side[self.closed] + FOOT * self.foot[self.closed]
        shift[self.cells[self.closed]] = self.shift[self.closed]
        return Closed(side, shift)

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


class Closed(NamedTuple):
    """Closed cells of an array (or of a (T, N) grid): ``side`` the contact side of a closed
    cell (0 or 1, plus :data:`FOOT` for a cell sealed over a meniscus slid down the face the
    tip rests on), -1 for every other cell; ``shift`` the volume added to a closed cell's liquid in
    :func:`closed_cell` (the sag of its end menisci at the closing, so that its pressure is
    continuous there; section 12 of docs/errata/lamellae.md)."""

    side: np.ndarray
    shift: np.ndarray

    @property
    def mask(self) -> np.ndarray:
        return np.asarray(self.side) >= 0

    def ravel(self) -> "Closed":
        return Closed(np.ravel(self.side), np.ravel(self.shift))


def closed_mask(closed) -> np.ndarray | bool:
    """The mask of the closed cells (False for None)."""
    return False if closed is None else closed.mask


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


# ------------------------------------------------------------------------------------------
# the closed cell: liquid below two touching tips (docs/errata/lamellae.md section 12)
# ------------------------------------------------------------------------------------------
#: meniscus case code of a closed cell (tips in contact, the liquid sealed below them); not a
#: code of the meniscus backends (0-9), not terminal: the cell dries when its volume reaches 0
CLOSED_CASE = 10
CLOSED_CASE_NAME = "closed"
#: added to a closed cell's contact side (:class:`Closed`) when the cell was sealed over a meniscus
#: pinned on the touching tip and slid down the face that tip rests on (a wedge of liquid between
#: the tip and that face, its contact line just above the foot): that face is wet up to the foot
#: only (docs/errata/lamellae.md section 12, "The closing of a slid meniscus")
FOOT = 2


def closed_geometry(theta_l, theta_r, d, side):
    """(A, s, g) of a closed cell: the area of its cross-section, the wetted length of the plate
    the touching tip rests on (the foot position, with its normal part removed: see below) and
    the gap of the touching tip.  Complex-safe (complex-step derivatives).

    Side 0 (tip A of the left plate on plate B): the polygon hinge A ``(0, 0)``, hinge B
    ``(d, 0)``, the foot ``F = (d, 0) + s_A u_B``, tip ``P_A = u_A``; side 1 (tip B on plate A):
    ``(0, 0)``, ``(d, 0)``, ``P_B = (d, 0) + u_B``, ``F = s_B u_A``.  Shoelace area; on the
    constraint (``F`` = the touching tip) ``A = d sin(theta_touching) / 2`` (a triangle of base d
    on the substrate); off it, the quadrilateral includes the sliver the opening tip leaves, which
    the liquid must fill.  The foot ``s`` is the foot position minus ``g`` times its derivative
    along the normal ``grad g / |grad g|^2``: equal to it on the constraint, with no normal
    derivative there (a tip that lifts off stays pinned at its corner: the wetted lengths do not
    change when the contact opens; what changes is the area, and a top meniscus of length g)."""
    tl, tr = theta_l, theta_r
    cl, sl, cr, sr = np.cos(tl), np.sin(tl), np.cos(tr), np.sin(tr)
    cd, sd = np.cos(tl - tr), np.sin(tl - tr)
    a = (np.asarray(side) % FOOT) == 0
    sA = cd - d * cr
    sB = cd + d * cl
    A0 = 0.5 * (d * sA * sr + (d + sA * cr) * sl - cl * sA * sr)
    A1 = 0.5 * (d * sr + (d + cr) * sB * sl - sB * cl * sr)
    g = np.where(a, d * sr, d * sl) + sd
    gl, gr = np.where(a, cd, d * cl + cd), np.where(a, d * cr - cd, -cd)  # grad g
    fl, fr = np.where(a, -sd, -sd - d * sl), np.where(a, sd + d * sr, sd)  # grad of the foot position
    foot = np.where(a, sA, sB)
    s = foot - g * (fl * gl + fr * gr) / (gl * gl + gr * gr)
    return np.where(a, A0, A1), s, g


def _closed_parts(theta_l, theta_r, V, d, alpha, depth, side, entry=False):
    """Energy, -pressure and the geometry of closed cells (complex-safe in theta and V).

    ``side``: the contact side, plus :data:`FOOT` for a cell closed over a slid meniscus (the face
    the tip rests on is wet up to the foot ``s``: ``2 cos(alpha)`` below becomes
    ``cos(alpha)(1 + s)``).

    ``entry``: the column recedes from the cell's open ends at the entry pressure (module
    :mod:`elastocap.lamellae.ends`): with ``e(v) = -cos(alpha)(2 + d) + g + k (A - v)^2 / 2``
    (the substrate included) and ``p = -k (A - v)``, ``p v = e`` is the quadratic
    ``p^2/(2k) + A p + C = 0``, ``C = cos(alpha)(2 + d) - g``, whose root near ``-C/A`` is
    ``p* = -2C / (A + sqrt(A^2 - 2C/k))``; below ``v* = A + p*/k`` the energy is
    ``E = V p* + d cos(alpha)`` (the column of cross-section v* over the fraction V/v* of the
    depth).  Without it the end menisci stay pinned: ``Phi = k delta^2 / 2`` for every deficit."""
    A, s, g = closed_geometry(theta_l, theta_r, d, side)
    ca = np.cos(alpha)
    # wetted length of the face the touching tip rests on: 1 for a cell closed over a pinned
    # meniscus (the corner liquid above the contact stays), the foot for one closed over a slid
    # meniscus (the wedge between the tip and the face has vanished at the contact)
    Lw = np.where(np.asarray(side) >= FOOT, s, 1.0 + 0.0 * s)
    T = A * d * d / 24.0  # Saint-Venant constant of the thin cross-section (width ~ d (1 - y/h))
    delta = A - V  # volume deficit per unit depth
    k = depth / (2.0 * T)  # stiffness of the two pinned end menisci, -dp/ddelta
    C = ca * (1.0 + Lw + d) - g
    disc = A * A - 2.0 * C / k
    disc = np.where(np.real(disc) > 0, disc, 0.0 * disc)  # (no root: A < C d^2/(6 w), the column leaves)
    p_star = -2.0 * C / (A + np.sqrt(disc))  # entry pressure (< 0) of the receding ends
    d_star = -p_star / k  # deficit at which the end menisci reach it
    pinned = np.real(delta) <= np.real(d_star)
    phi = 0.5 * k * delta ** 2
    E = -ca * (1.0 + Lw) + g + phi  # the wetted lengths (see closed_cell)
    dphi = k * delta  # = -pressure
    if entry:
        E = np.where(pinned, E, V * p_star + d * ca)
        dphi = np.where(pinned, dphi, -p_star)
    return E, dphi, A, s, g, pinned, k, d_star


def closed_cell_energy(theta_l, theta_r, V, d, alpha, depth, side, entry=False):
    """E of closed cells (units sigma L^2 per depth; the convention of the meniscus: the wet
    substrate is not counted)."""
    return _closed_parts(theta_l, theta_r, V, d, alpha, depth, side, entry)[0]


def closed_cell(theta_l, theta_r, V, d, alpha, depth, side, entry=False):
    """(E, M_left, M_right, pressure, A, s, pinned_ends) of closed cells.

    ``E = -2 cos(alpha) + g + Phi(A - V)``: the wetted lengths stay those of the pinned meniscus
    the cell closed over (1 and 1: the liquid above the contact point, in the corner between the
    touching tip and the face it rests on, is taken to stay; without it the wetting of that face
    drives the foot to the other tip, a corner-on-corner contact the one-sided constraint does not
    describe).  A cell closed over a meniscus slid down that face (``side >= FOOT``) has no such
    corner liquid: ``E = -cos(alpha)(1 + s) + g + Phi(A - V)``, the limit of the slid 2-D
    meniscus's energy ``arc - cos(alpha)(1 + L_w)`` as its wedge closes (``arc -> 0``,
    ``L_w -> s``).  The moments ``M = -dE/dtheta`` at fixed V are

        M = -dg/dtheta + p dA/dtheta - dPhi/dtheta|_(A - V)

    (the top meniscus a lifting tip opens, the liquid pressure ``p = dE/dV = -Phi'`` on the
    change of the cross-section, the change of the end menisci's compliance), computed as the
    complex-step derivative of ``E`` (exact to round-off).  ``entry``: with the receding ends
    (:func:`_closed_parts`).  Finite for every state: nothing in it grows like 1/gap (tested
    against differences of E)."""
    if not np.isfinite(depth):
        raise ValueError("a closed cell needs a finite depth W/L (geometry.W): its liquid leaves through the "
                         "two open ends of the cell")
    tl, tr, V = (np.asarray(x, float) for x in (theta_l, theta_r, V))
    side = np.asarray(side)
    h = 1e-30
    E, dphi, A, s, g, pinned, _, _ = _closed_parts(tl, tr, V, d, alpha, depth, side, entry)
    ML = -np.imag(_closed_parts(tl + 1j * h, tr, V, d, alpha, depth, side, entry)[0]) / h
    MR = -np.imag(_closed_parts(tl, tr + 1j * h, V, d, alpha, depth, side, entry)[0]) / h
    return np.real(E), ML, MR, -np.real(dphi), A, s, pinned


def closed_face(theta_l, theta_r, V, d, alpha, depth, side):
    """Area of each end face of closed cells with receding ends: the cross-section of the liquid,
    ``V`` for a full column (at most A), ``v* = A - d_star`` for a receded one."""
    _, _, A, _, _, _, _, d_star = _closed_parts(np.asarray(theta_l, float), np.asarray(theta_r, float),
                                                np.asarray(V, float), d, alpha, depth, np.asarray(side))
    return np.minimum(np.maximum(np.asarray(V, float), A - d_star), A)


def closing_shift(theta_l, theta_r, V, pressure, d, alpha, depth, side, entry=False, fraction=None):
    """Volume shift of cells that close at liquid pressure ``pressure`` (units sigma/L; the
    pinned meniscus's ``-curvature`` at the closing): the end menisci of the cell (which the
    2-D meniscus does not see) sag at that pressure, so the closed cell starts at it: the
    deficit ``A - V - shift`` is ``-pressure / k`` (pinned ends), at least 0:
    the 2-D meniscus between nearly touching tips can report any pressure (its sag holds only
    ~gap^2 of liquid, so ``V - A`` of order gap^2 swings it between -inf and +inf), the end
    menisci of the real cell hold it at most flat (a bulging end would spill the liquid on the
    outer faces, not modelled).  ``entry``: a cell whose column had receded from its ends
    (:mod:`elastocap.lamellae.ends`, fraction ``f = V / v(pressure)`` of the depth) closes with
    the same fraction: ``V + shift = f (A - d_star)`` (the closed cell's own entry deficit: its
    entry pressure differs from the open cell's by the compliance of its pinned end menisci,
    a few per cent).  ``fraction``: that ``f`` where the caller knows it (a slid meniscus, whose
    column the pinned arc does not describe: :func:`elastocap.lamellae.ends.column_fraction`)."""
    tl, tr, V = np.asarray(theta_l, float), np.asarray(theta_r, float), np.asarray(V, float)
    _, _, A, _, _, _, k, d_star = _closed_parts(tl, tr, V, d, alpha, depth, np.asarray(side), entry)
    pressure = np.asarray(pressure, float)
    delta = np.maximum(-pressure / k, 0.0)
    f = np.ones(np.shape(V))
    if entry:
        from elastocap.lamellae.ends import pinned_arc

        sag = pressure < 0
        with np.errstate(invalid="ignore", divide="ignore"):
            v_open = pinned_arc(tl, tr, np.where(sag, pressure, -1.0), d, alpha)[0]
        f = np.where(sag & np.isfinite(v_open), np.minimum(1.0, V / np.where(sag, v_open, 1.0)), 1.0)
        if fraction is not None:
            f = np.where(np.isfinite(fraction), np.minimum(1.0, fraction), f)
        # a receded column closes at the closed cell's entry state with the same fraction f
        delta = np.where(f < 1.0, d_star, np.minimum(delta, d_star))
    return f * (A - delta) - V


def closed_evaporating_length(A, law: str, depth: float):
    """Evaporating length of a closed cell: its two end faces (cross-section ``A`` each), the top
    being sealed; 0 under the paper's law (no ends: the sealed liquid never evaporates)."""
    if law == "paper" or not np.isfinite(depth):
        return np.zeros(np.shape(A))
    return 2.0 * np.asarray(A, float) / depth
