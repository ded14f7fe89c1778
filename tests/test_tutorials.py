"""The tutorials under docs/tutorials/ run, each as its own process into a temporary folder,
and write every figure their pages embed; their printed results are checked too.

The docs build (docs/hooks/build_hooks.py) runs the same scripts into the site.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

TUTORIALS = Path(__file__).parents[1] / "docs" / "tutorials"
SCRIPTS = sorted(TUTORIALS.glob("[0-9][0-9]_*.py"))
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
_FIGURE = re.compile(r"\]\(figures/([^/)]+)/([^)]+)\)")


def embedded(page: Path) -> list[tuple[str, str]]:
    """``(tutorial stem, file)`` of every figure the page embeds."""
    return _FIGURE.findall(page.read_text())


def check_output(stem: str, out: str) -> None:
    """What each tutorial must have printed: the numbers its page explains."""
    if stem == "01_reproduce_the_paper":
        assert "paper-fig4 paper SUCCESS 12.99 s" in out
        dev = float(re.search(r"largest deviation (\S+)", out).group(1))
        assert dev < 1e-5, out  # the authors' stored digits: paper mode is their computation
        assert "11 figures" in out
    elif stem == "02_your_own_reference":
        assert re.search(r"\|error\| = 0\.0e\+00", out), out  # exact first derivative
        final = float(re.search(r"-> (\S+) m in", out).group(1))
        assert out.count("SUCCESS") == 1 and final < 1e-3, out
    elif stem == "03_tune_the_gains":
        lines = out.splitlines()
        assert "SUCCESS" in lines[0] and "SUCCESS" in lines[1], out
        assert "THROTTLE_UNDEFINED" in lines[2] and "slack -" in lines[2], out
    elif stem == "04_map_a_region":
        assert "63 runs in" in out and "(0 already stored)" in out, out
        counts = re.search(r"Counter\((\{.*\})\)", out).group(1)
        assert sum(int(n) for n in re.findall(r": (\d+)", counts)) == 63, out
        assert "SUCCESS" in counts and "CABLE_SLACK" in counts, out
    elif stem == "05_export_to_c":
        assert "0 inside the domain; 2 for the bad state" in out, out
        rel = [float(x) for x in re.search(r"U (\S+), omega_r (\S+)", out).groups()]
        assert max(rel) <= 1e-12, out
    else:
        pytest.fail(f"no check of {stem}'s output: add one to tests/test_tutorials.py")


@pytest.mark.parametrize("script", SCRIPTS, ids=[p.stem for p in SCRIPTS])
def test_tutorial_runs_and_writes_its_figures(script: Path, tmp_path: Path) -> None:
    if script.stem == "05_export_to_c" and shutil.which("gcc") is None:
        pytest.skip("gcc not found on PATH: the C tutorial cannot compile")
    out = tmp_path / "out"
    done = subprocess.run([sys.executable, str(script), str(out)], capture_output=True,
                          text=True, timeout=300, cwd=tmp_path)  # fmt: skip
    assert done.returncode == 0, done.stderr[-3000:]
    assert "Traceback" not in done.stderr, done.stderr[-3000:]
    figures = embedded(script.with_suffix(".md"))
    assert figures, f"{script.with_suffix('.md').name} embeds no figure"
    for stem, name in figures:
        assert stem == script.stem, f"{script.stem}'s page embeds a figure of {stem}"
        path = out / name
        assert path.is_file(), f"{script.name} did not write {name}"
        head = path.read_bytes()[:8]
        assert head == PNG_MAGIC and path.stat().st_size > 10_000, f"{name} is not a figure"
    check_output(script.stem, done.stdout)


def test_every_tutorial_has_a_page_in_the_nav() -> None:
    assert len(SCRIPTS) >= 4
    nav = (TUTORIALS.parents[1] / "mkdocs.yml").read_text()
    index = (TUTORIALS / "index.md").read_text()
    for script in SCRIPTS:
        page = script.with_suffix(".md")
        assert page.is_file(), f"{script.name} has no page {page.name}"
        assert f"tutorials/{page.name}" in nav, f"{page.name} is not in mkdocs.yml's nav"
        assert f"]({page.name})" in index, f"tutorials/index.md does not link {page.name}"
        # the docs build replaces this line with what the script printed
        assert f"<!-- output of {script.name} -->" in page.read_text(), page.name
