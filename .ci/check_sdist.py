"""CI: the source distribution holds what README.md refers to (examples, docs, benchmarks).

Usage: ``python .ci/check_sdist.py dist/ctrl_uncertain-*.tar.gz``.
"""

import sys
import tarfile

with tarfile.open(sys.argv[1]) as tar:
    names = {"/".join(n.split("/")[1:]) for n in tar.getnames()}
wanted = [
    "README.md",
    "examples/dual_stage_hdd.toml",
    "examples/walkthrough.py",
    "docs/index.rst",
    "docs/conf.py",
    "benchmarks/README.md",
    "benchmarks/readme_robust.py",
    "tests/test_uss.py",
    "ctrl_uncertain/__init__.py",
]
missing = [w for w in wanted if w not in names]
generated = sorted(n for n in names if n.startswith(("docs/_build/", "docs/generated/")))
if missing or generated:
    sys.exit(f"sdist lacks {missing} or holds build output {generated[:5]}")
print(f"sdist: {len(names)} files, with examples/, docs/, benchmarks/ and tests/")
