"""The scenario costs of one stage of :func:`~ctrl_uncertain.robust.robust_h2syn`.

One evaluation (a BFGS trial step) closes every scenario's loop, computes its real
Schur form (stability), its H2 cost and the barrier of
:func:`~ctrl_uncertain.robust._stabilise.abscissa_barrier`; an accepted step adds the
adjoint gradients (lazily, on the Schur forms held).  With ``n_jobs=2`` the scenarios
are split in two parts: the second lives in a worker process (:mod:`._worker`, its
matrices sent once per stage) and is evaluated there while this process evaluates the
first.  LAPACK's Schur and Sylvester solvers hold Python's lock, so threads would not
run them side by side; a process does.  The per-scenario costs and gradients come back
and are combined in scenario order: the design is the same as in one process (up to
the rounding of the barrier's sum over both parts, when it is active).

Most trial steps of a line search destabilise a scenario, and their cost is then
infinite whatever the other scenarios give: the part that finds one sets a byte both
processes share (:class:`_StopFlag`), and the other part stops at its next scenario
instead of finishing its Schur forms for nothing.
"""

from __future__ import annotations

import mmap
import os
import pickle
import subprocess
import sys
import tempfile
import weakref
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from ._stabilise import _closed_a, abscissa_barrier

__all__: list[str] = []


class _StopFlag:
    """One byte in a memory-mapped file, shared by this process and the worker.

    Set by the part whose Schur forms first show a scenario at or beyond the margin;
    the other part checks it before each scenario.  The file is the pool's own (a
    temporary file, removed when the pool closes).
    """

    def __init__(self, path: str):
        self._file = open(path, "r+b")  # noqa: SIM115 - closed by close()
        try:
            self._map = mmap.mmap(self._file.fileno(), 1)
        except OSError:
            self._file.close()
            raise

    def clear(self) -> None:
        self._map[0] = 0

    def set(self) -> None:
        self._map[0] = 1

    def is_set(self) -> bool:
        return self._map[0] != 0

    def close(self) -> None:
        self._map.close()
        self._file.close()


class _Part:
    """Costs, barrier and lazy gradients of a set of scenarios, in this process.

    ``stop``: a :class:`_StopFlag` shared with the other part (or None).
    """

    def __init__(self, scen, discrete: bool, band: float, margin: float, stop=None):
        self.scen, self.discrete, self.band, self.margin = scen, discrete, band, margin
        self.stop = stop if margin is not None else None
        self._held = None

    def cost(self, a, b, c, d):
        """``(J, ψ)``; ``J = None`` when a scenario has abscissa ≥ −margin (this part's
        or, through ``stop``, the other part's)."""
        forms: list = []
        opts = {"margin": self.margin, "forms": forms, "stop": self.stop}
        if self.discrete:
            J, grads = self.scen.cost(a, b, c, "lazy", d, **opts)
        else:
            J, grads = self.scen.cost(a, b, c, "lazy", **opts)
        if grads is None:
            self._held = None
            return None, 0.0
        psi, psi_grad = 0.0, None
        if self.band is not None:  # None: costs only (no margin, no barrier)
            psi, psi_grad = abscissa_barrier(
                forms, self.scen, b, c, self.band, self.margin, self.discrete
            )
        self._held = (grads, psi_grad, psi)
        return J, psi

    def gradient(self, floor):
        """Per-scenario cost gradients and the summed barrier gradient (or None)."""
        grads, psi_grad, psi = self._held
        return list(grads(floor)), (psi_grad() if psi else None)


class StageCost:
    """``(J, ψ, gradient)`` of a controller over one stage's scenarios.

    ``band``, ``margin``: those of the barrier and the stability test; both ``None`` for
    the costs alone.  One instance at a time per pool (each sends its part).

    ``gradient(floor)`` gives the per-scenario cost gradients (scenarios with
    ``J < floor`` get zeros in discrete time) and the barrier's, of the last call.
    """

    def __init__(self, scen, discrete: bool, band: float, margin: float, pool=None):
        N = scen.size
        self.pool = pool if pool is not None and N >= 2 else None
        if self.pool is None:
            self.local = _Part(scen, discrete, band, margin)
            return
        half = (N + 1) // 2
        n, nz, nw = scen.n, scen.nz, scen.nw
        first = type(scen)(scen.packed[:half], n, nz, nw)
        self.local = _Part(first, discrete, band, margin, self.pool.stop)
        self.pool.call("part", scen.packed[half:], n, nz, nw, discrete, band, margin)

    def __call__(self, a, b, c, d):
        if self.pool is not None:
            if self.pool.stop is not None:  # the worker is idle: it answered the last message
                self.pool.stop.clear()
            self.pool.send("cost", a, b, c, d)
        J, psi = self.local.cost(a, b, c, d)
        if self.pool is not None:
            J2, psi2 = self.pool.receive()
            J = None if J is None or J2 is None else np.concatenate([J, J2])
            psi += psi2
        if J is None:
            return None, 0.0, None

        def gradient(floor):
            if self.pool is not None:
                self.pool.send("grad", floor)
            gs, gp = self.local.gradient(floor)
            if self.pool is not None:
                gs2, gp2 = self.pool.receive()
                gs = [np.concatenate([x, y]) for x, y in zip(gs, gs2, strict=True)]
                if gp is None or gp2 is None:
                    gp = gp if gp2 is None else gp2
                else:
                    gp = [x + y for x, y in zip(gp, gp2, strict=True)]
            return gs, gp

        return J, psi, gradient


class WorkerPool:
    """One worker process (``python -m ctrl_uncertain.robust._worker``) over pipes.

    A plain subprocess, not :mod:`multiprocessing`: it imports neither the caller's
    ``__main__`` (a script without a ``__name__`` guard would run again) nor a fork of
    a threaded process.  Pickled messages; the worker exits when its input closes.
    """

    def __init__(self):
        # the package as this process found it (also when not installed)
        root = str(Path(__file__).resolve().parents[2])
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join(p for p in (root, env.get("PYTHONPATH")) if p)
        self.stop, self.stop_path = _new_flag()  # (None, "") without a temporary file
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "ctrl_uncertain.robust._worker", self.stop_path],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            env=env,
        )
        self._finalizer = weakref.finalize(self, _stop, self.proc, self.stop, self.stop_path)
        self._threads: ThreadPoolExecutor | None = None

    def send(self, *message) -> None:
        pickle.dump(message, self.proc.stdin, protocol=pickle.HIGHEST_PROTOCOL)
        self.proc.stdin.flush()

    def receive(self):
        try:
            status, value = pickle.load(self.proc.stdout)
        except EOFError:
            raise RuntimeError("robust_h2syn: the worker process ended (n_jobs=2)") from None
        if status == "error":
            raise RuntimeError(f"robust_h2syn: the worker process failed: {value}")
        return value

    def call(self, *message):
        self.send(*message)
        return self.receive()

    def abscissa(self, scen, Ak, Bk, Ck, Dk, discrete: bool) -> np.ndarray:
        """``scen.abscissa`` with the eigenvalues of the two halves in two threads.

        NumPy's ``eigvals`` releases the GIL, so this process's second core (while the
        worker waits) computes half; per matrix the same call, so the same values.
        """
        A = _closed_a(scen, Ak, Bk, Ck, Dk)
        half = (A.shape[0] + 1) // 2
        if half < 2:
            ev = np.linalg.eigvals(A)
        else:
            if self._threads is None:
                self._threads = ThreadPoolExecutor(max_workers=2)
            ev = np.concatenate(list(self._threads.map(np.linalg.eigvals, (A[:half], A[half:]))))
        if discrete:
            return np.log(np.maximum(np.max(np.abs(ev), axis=1), 1e-300))
        return np.max(ev.real, axis=1)

    def close(self) -> None:
        self._finalizer()
        if self._threads is not None:
            self._threads.shutdown()


def _new_flag() -> tuple[_StopFlag | None, str]:
    """A stop flag in a new temporary file; ``(None, "")`` where none can be made (the
    parts then finish their scenarios: the same costs, more time)."""
    try:
        fd, path = tempfile.mkstemp(prefix="ctrl_uncertain_stop_")
    except OSError:
        return None, ""
    try:
        try:
            os.write(fd, b"\0")
        finally:
            os.close(fd)
        return _StopFlag(path), path
    except OSError:  # e.g. no memory map on this file system: the pool's own file goes
        os.remove(path)
        return None, ""


def _stop(proc, stop: _StopFlag | None, flag_path: str) -> None:
    if proc.poll() is None:
        proc.stdin.close()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:  # pragma: no cover - a hung worker
            proc.kill()
            proc.wait()
    proc.stdout.close()
    if stop is None:
        return
    stop.close()
    try:
        os.remove(flag_path)  # the pool's own temporary file
    except FileNotFoundError:  # pragma: no cover - removed by someone else
        pass
