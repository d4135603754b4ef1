"""Worker process of :class:`~ctrl_uncertain.robust._stage_cost.WorkerPool`.

Reads pickled ``(kind, *args)`` messages on standard input and answers each with
``("ok", value)`` or ``("error", text)`` on standard output, one BLAS thread.  Its
argument: the path of the pool's stop flag (:class:`~._stage_cost._StopFlag`; empty for
none).

* ``("part", packed, n, nz, nw, discrete, band, margin)``: hold these scenarios;
* ``("cost", A_K, B_K, C_K, D_K)``: their ``(J or None, ψ)``;
* ``("grad", floor)``: the gradients of the last cost.
"""

from __future__ import annotations

import pickle
import sys


def main() -> None:
    """Serve messages until standard input closes."""
    inp, out = sys.stdin.buffer, sys.stdout.buffer
    sys.stdout = sys.stderr  # nothing else may write to the message stream
    from threadpoolctl import threadpool_limits

    from ._scenarios import _Scenarios
    from ._stage_cost import _Part, _StopFlag
    from .discrete import _DiscreteScenarios

    part, stop = None, (_StopFlag(sys.argv[1]) if sys.argv[1:] and sys.argv[1] else None)
    with threadpool_limits(limits=1):
        while True:
            try:
                kind, *args = pickle.load(inp)
            except EOFError:
                return
            try:
                if kind == "part":
                    packed, n, nz, nw, discrete, band, margin = args
                    cls = _DiscreteScenarios if discrete else _Scenarios
                    part, value = _Part(cls(packed, n, nz, nw), discrete, band, margin, stop), None
                elif kind == "cost":
                    value = part.cost(*args)
                elif kind == "grad":
                    value = part.gradient(*args)
                else:
                    raise ValueError(f"unknown message {kind!r}")
                reply = ("ok", value)
            except Exception as exc:  # noqa: BLE001 - reported to the caller, who raises
                reply = ("error", f"{type(exc).__name__}: {exc}")
            pickle.dump(reply, out, protocol=pickle.HIGHEST_PROTOCOL)
            out.flush()


if __name__ == "__main__":
    main()
