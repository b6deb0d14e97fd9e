"""Output observables of an integrated plate array on its output grid, serial or on a second thread.

Split out of ``dynamics.py`` (#12 item 1); the names are importable from there too.
"""

from __future__ import annotations

import numpy as np

from elastocap.lamellae.array_model import ArrayModel
from elastocap.lamellae.eom import plate_rates

def _wet_on_grid(t, dry_time, wet_init):
    """(T, N) wet mask: initially wet and not yet dried."""
    with np.errstate(invalid="ignore"):
        dried = np.asarray(t)[:, None] >= dry_time[None, :]
    return wet_init[None, :] & ~dried


def observables(model: ArrayModel, theta, V, wet, closed=None) -> dict:
    """Cell observables, plate rates and total energy on a (T, N) grid in one vectorised call;
    ``closed``: the closed cells of each frame (a (T, N) :class:`~elastocap.lamellae.contact.Closed`; None: none)."""
    th = np.atleast_2d(np.asarray(theta, float))
    T = th.shape[0]
    n = model.n
    W = np.broadcast_to(np.asarray(wet, bool), th.shape)
    Vv = np.where(W, np.atleast_2d(np.asarray(V, float)), 0.0)
    Ve = model.effective_volume(Vv, W)
    th_r = np.roll(th, -1, axis=1).ravel()
    if closed is not None and np.any(closed.mask):
        cs = closed.ravel()
        st = model._menisc("cell_state", th.ravel(), th_r, np.where(cs.mask, 0.0, Ve.ravel()))
        st = model.closed_state(th.ravel(), th_r, Ve.ravel(), cs, st)
    else:
        st = model._menisc("cell_state", th.ravel(), th_r, Ve.ravel())
    if getattr(model, "ends", False):  # receded columns (elastocap.lamellae.ends)
        from elastocap.lamellae import ends as _ends

        st, _ = _ends.apply(model, th.ravel(), th_r, Ve.ravel(), st, closed.ravel() if closed is not None else None)

    def grid(x):
        return np.asarray(x).reshape(T, n)

    M = np.where(W, grid(st.M_left), 0.0) + np.roll(np.where(W, grid(st.M_right), 0.0), 1, axis=1)
    rate = plate_rates(th, M, model.k_b)
    energy = (0.5 * model.k_b * np.sum((th - 0.5 * np.pi) ** 2, axis=1)
              + np.sum(np.where(W, grid(st.energy), 0.0), axis=1))
    return dict(theta=th, V=Vv, wet=np.array(W), case=grid(st.case).astype(np.int16),
                L_wet_left=grid(st.L_wet_left), L_wet_right=grid(st.L_wet_right),
                arc_length=np.where(W, grid(st.arc_length), 0.0), half_angle=grid(st.half_angle),
                radius=grid(st.radius), M=M, rate=rate,
                max_rate=np.max(np.abs(rate), axis=1), energy=energy)


class _BackgroundObservables:
    """The observables of finished output frames, computed on a second thread during the run.

    Why: the observables of every output time and cell are solved by kernels that release
    the GIL, and computed at the end they were a large part of a run's wall time while the
    second core idled.  A frame is final once the step that emitted it has been checked for
    drying events (``dry_time`` only gains times later than every frame already emitted), so
    :meth:`feed`, called before each step, hands the frames emitted so far to one worker
    thread in blocks of about :attr:`BLOCK_CELLS` cells; :meth:`collect` returns the blocks
    for the first frames and :func:`_finish` computes the rest.  Frames and cells are
    independent in :func:`observables`, so the result is bitwise that of one call.
    """

    BLOCK_CELLS = 32768

    def __init__(self, model: ArrayModel, wet_init):
        self.model, self.wet_init = model, np.asarray(wet_init, bool).copy()
        self.frames = max(1, self.BLOCK_CELLS // max(1, model.n))
        self.next, self.blocks, self.pool = 0, [], None

    @staticmethod
    def wanted(model: ArrayModel) -> bool:
        """With kernels that release the GIL and more than one thread allowed for meniscus work
        (``meniscus_jit.num_threads``: ``ELASTOCAP_NUM_THREADS``, 1 in each of n local dask
        workers on n cores)."""
        b = model.backend
        return bool(getattr(b, "releases_gil", lambda: False)()) and getattr(b, "num_threads", lambda: 1)() > 1

    def _work(self, t, Y, dry_time):
        n = self.model.n
        with self.model.backend.single_threaded():  # the main thread runs the stepper beside it
            return observables(self.model, Y[:, :n], Y[:, n:], _wet_on_grid(t, dry_time, self.wet_init))

    def feed(self, out_t, out_y, dry_time) -> None:
        """Submit the frames emitted so far, in whole blocks (every one of them is final)."""
        while len(out_t) - self.next >= self.frames:
            a, b = self.next, self.next + self.frames
            if self.pool is None:
                from concurrent.futures import ThreadPoolExecutor

                self.pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="elastocap-observables")
            t = np.array(out_t[a:b], float)
            Y = np.array(out_y[a:b], float)
            self.blocks.append((a, b, self.pool.submit(self._work, t, Y, np.array(dry_time, float))))
            self.next = b

    def collect(self, n_frames: int):
        """(first frame not covered, list of observable dicts) of the blocks within ``n_frames``
        (frames beyond it were dropped by the caller, e.g. at a steady state)."""
        done, upto = [], 0
        try:
            for a, b, fut in self.blocks:
                res = fut.result()  # re-raises what observables raised
                if a >= n_frames:
                    continue
                if b > n_frames:
                    res = {k: v[: n_frames - a] for k, v in res.items()}
                done.append(res)
                upto = min(b, n_frames)
        finally:
            self.close()
        return upto, done

    def close(self) -> None:
        if self.pool is not None:
            self.pool.shutdown(wait=True, cancel_futures=True)
            self.pool = None
