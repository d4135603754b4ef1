"""Time the README's robust snippet exactly as written (issue 17: it must finish in ≤ 60 s).

Run ``python benchmarks/readme_robust.py`` from the repository root.  The snippet
(identification of the 15-drive synthetic batch, the 3-parameter uncertain model, the
track-following problem, ``robust_h2syn`` with its defaults, ``print``) is extracted
from ``README.md`` and executed; the script prints the wall time of each statement and
the total, beside the 591 s (457 s of it the then-default bound SDP) that issue 17
measured for the same snippet before.  ``--bound`` also times ``bound=True``.  Not a
test; nothing gates on the time.
"""

from __future__ import annotations

import argparse
import os
import re
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
BEFORE_S = 591.0  # issue 17: the README robust snippet before (bound=True default)
TARGET_S = 60.0


def _snippets() -> tuple[str, str]:
    """The README's identification block and the first lines of its robust block."""
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    ident = next(b for b in blocks if "from_models" in b)
    robust = next(b for b in blocks if "robust_h2syn" in b)
    robust = robust.split("\nfrom concurrent", 1)[0]  # the factory-size part needs files
    return ident, robust


def _timed(code: str, env: dict) -> list[tuple[str, float, float]]:
    """``(statement, wall s, CPU s)`` per statement (CPU: this process, all threads)."""
    out = []
    for stmt in [s for s in code.splitlines() if s.strip() and not s.startswith("#")]:
        t0, c0 = time.perf_counter(), time.process_time()
        exec(compile(stmt, "README.md", "exec"), env)  # noqa: S102 - the README's code
        out.append(
            (stmt.split("#")[0].strip(), time.perf_counter() - t0, time.process_time() - c0)
        )
    return out


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bound", action="store_true", help="also time bound=True")
    args = ap.parse_args(argv)
    ident, robust = _snippets()
    env: dict = {}
    with tempfile.TemporaryDirectory() as work:  # the snippet writes batch.npz, lft.mat
        os.chdir(work)
        rows = _timed(ident, env)
        rows += _timed(robust, env)
        if args.bound:
            rows += _timed("design_b = cu.robust_h2syn(P, nmeas, ncon, bound=True)", env)
        os.chdir(ROOT)
    print()
    width = max(len(s) for s, _, _ in rows)
    print(f"{'statement':{width}s}  {'wall':>9s}  {'CPU':>9s}")
    for stmt, t, c in rows:
        print(f"{stmt:{width}s}  {t:7.1f} s  {c:7.1f} s")
    robust = [(t, c) for s, t, c in rows if "robust_h2syn" in s or "track_following" in s]
    robust_t, robust_c = (sum(v) for v in zip(*robust, strict=True))
    total = sum(t for _, t, _ in rows)
    print(
        f"\nrobust part {robust_t:.1f} s wall, {robust_c:.1f} s CPU (issue 18 target for the "
        f"design: 20 s); whole snippet {total:.1f} s "
        f"(target {TARGET_S:.0f} s: {'met' if total <= TARGET_S else 'NOT met'}); "
        f"before: {BEFORE_S:.0f} s, ratio before / now {BEFORE_S / total:.1f}x"
    )


if __name__ == "__main__":
    main()
