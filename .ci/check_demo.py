"""CI: the demo folder holds every promised, non-empty file, and report.html parses."""

import html.parser
import sys
from pathlib import Path

from ctrl_uncertain.report import FIGURES

out = Path(sys.argv[1])
promised = ["model.json", "uncertain.json", "lft.mat", "report.html"]
promised += [f"figures/{name}" for name in FIGURES]
missing = [
    name for name in promised if not (out / name).is_file() or not (out / name).stat().st_size
]
if missing:
    sys.exit(f"demo output lacks or has empty: {missing}")


class _Checker(html.parser.HTMLParser):
    def __init__(self):
        super().__init__()
        self.stack, self.images = [], 0

    def handle_starttag(self, tag, attrs):
        if tag == "img":
            self.images += dict(attrs).get("src", "").startswith("data:image/png;base64,")
        elif tag not in ("meta", "br"):
            self.stack.append(tag)

    def handle_endtag(self, tag):
        if not self.stack or self.stack.pop() != tag:
            raise SystemExit(f"report.html: unbalanced </{tag}>")


checker = _Checker()
checker.feed((out / "report.html").read_text(encoding="utf-8"))
checker.close()
if checker.stack:
    sys.exit(f"report.html: unclosed tags {checker.stack}")
if checker.images != len(FIGURES):
    sys.exit(f"report.html embeds {checker.images} images, expected {len(FIGURES)}")
print(f"demo output complete: {len(promised)} files, report.html parses")
