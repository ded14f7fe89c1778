"""Check that the maths of the built site renders: open each page that holds maths in headless
Chromium and count the formulas KaTeX rendered, and those it could not.

Usage: python docs/hooks/check_math.py build/site [CHROMIUM]   (exit 1 on a failure)
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--no-first-run",
    "--disable-component-update",
    "--disable-sync",
    "--virtual-time-budget=20000",
    "--dump-dom",
]

# KaTeX replaces the \( ... \) text inside each .arithmatex element with its own output
UNRENDERED = re.compile(r'class="arithmatex">(?!\s*(?:<span>)?\s*<span class="katex)')


def check(site: Path, chromium: str) -> list[str]:
    problems = []
    for page in sorted(site.rglob("*.html")):
        source = page.read_text(encoding="utf-8")
        expected = source.count('class="arithmatex"')
        if expected == 0:
            continue
        with tempfile.TemporaryDirectory() as profile:
            dom = subprocess.run(
                [chromium, *FLAGS, f"--user-data-dir={profile}", page.resolve().as_uri()],
                capture_output=True,
                text=True,
                timeout=180,
                check=False,
            ).stdout
        unrendered = len(UNRENDERED.findall(dom))
        rendered = dom.count('class="arithmatex"') - unrendered if dom else 0
        errors = dom.count("katex-error")
        where = page.relative_to(site)
        print(f"{where}: {expected} formulas, {rendered} rendered by KaTeX, {errors} errors")
        if rendered < expected or errors:
            problems.append(f"{where}: {expected - rendered} not rendered, {errors} KaTeX errors")
    return problems


def main(argv: list[str]) -> int:
    site = Path(argv[0]) if argv else Path("build/site")
    chromium = argv[1] if len(argv) > 1 else (shutil.which("chromium") or "")
    if not chromium:
        print("check_math: chromium not found: pass its path as the second argument")
        return 2
    problems = check(site, chromium)
    for p in problems:
        print("check_math:", p, file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
