"""MkDocs hooks for the tetherbar site (listed under ``hooks:`` in ``mkdocs.yml``).

- ``cli.md`` is generated at build time from ``tetherbar --help`` and ``tetherbar COMMAND
  --help`` (in-process, through :func:`tetherbar.cli.main`), so the page cannot go stale and
  nothing generated is committed.
- The KaTeX files (fetched at a pinned version by ``docs/build.sh`` into
  ``build/docs-vendor/``, or ``$TETHERBAR_DOCS_VENDOR``) are added to the site under
  ``assets/katex/``, so the maths renders offline, from the site itself.
- The tutorials (``docs/tutorials/NN_name.py``) are run at build time, each into
  ``tutorials/figures/NN_name/`` under ``build/docs-tutorials/``, with what it printed in
  ``output.txt``; their figures are added to the site, where the tutorial pages embed them
  (and include ``output.txt`` through ``pymdownx.snippets``). A tutorial that fails fails the
  build.
"""

from __future__ import annotations

import contextlib
import io
import logging
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from mkdocs.exceptions import PluginError
from mkdocs.structure.files import File, Files

ROOT = Path(__file__).resolve().parents[2]
log = logging.getLogger("mkdocs.hooks.tutorials")
HELP_COLUMNS = "100"  # argparse wraps at $COLUMNS - 2: a fixed width, whatever the terminal
_COMMAND = re.compile(r"^ {4}([a-z][a-z0-9-]*)(?: |$)")
# a Sphinx role left in a docstring, as Markdown renders it: :func:<code>~a.b.name</code>
_ROLE = re.compile(r":(?:func|class|meth|mod|data|attr|exc|obj):<code>(~)?([^<]*)</code>")


def _help(argv: list[str]) -> str:
    from tetherbar.cli import main

    out, err = io.StringIO(), io.StringIO()
    old = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = HELP_COLUMNS
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main([*argv, "--help"])
    finally:
        if old is None:
            del os.environ["COLUMNS"]
        else:
            os.environ["COLUMNS"] = old
    if code != 0 or not out.getvalue().strip():
        raise PluginError(
            f"`tetherbar {' '.join(argv)} --help` exited with {code}: {err.getvalue()[:300]}"
        )
    return out.getvalue().rstrip() + "\n"


def commands(top_help: str) -> list[str]:
    """The subcommands listed under "positional arguments" in ``tetherbar --help``."""
    section = top_help.split("positional arguments:", 1)[-1].split("\noptions:", 1)[0]
    names = [m.group(1) for line in section.splitlines() if (m := _COMMAND.match(line))]
    if not names:
        raise PluginError("no subcommand found in `tetherbar --help`")
    return names


def cli_markdown() -> str:
    """The text of ``cli.md``: the top-level help, then each subcommand's help."""
    top = _help([])
    names = commands(top)
    parts = [
        "# The command line\n",
        "Generated from `tetherbar --help` and `tetherbar COMMAND --help` when the site is "
        "built, so it matches the installed version. The exit statuses, common to every "
        "command, are at the end of the first section.\n",
        "Commands: " + ", ".join(f"[`{n}`](#{n})" for n in names) + ".\n",
        "## tetherbar\n",
        f"```text\n{top}```\n",
    ]
    for name in names:
        parts.append(f"## tetherbar {name} {{#{name}}}\n")
        parts.append(f"```text\n{_help([name])}```\n")
    return "\n".join(parts)


def _role(match: re.Match[str]) -> str:
    name = match.group(2)
    return f"<code>{name.rsplit('.', 1)[-1] if match.group(1) else name}</code>"


def on_page_content(html: str, **kwargs: Any) -> str:
    """Show the docstrings' Sphinx roles (``:func:`name```) as code, without the role."""
    return _ROLE.sub(_role, html)


def vendor_dir() -> Path:
    return Path(os.environ.get("TETHERBAR_DOCS_VENDOR", ROOT / "build" / "docs-vendor"))


#: Where the tutorials write at build time: a base path of ``pymdownx.snippets`` in
#: ``mkdocs.yml``, from which the pages include what each tutorial printed.
TUTORIALS_BUILD = ROOT / "build" / "docs-tutorials"


#: The tutorial scripts, in their order: ``docs/tutorials/NN_name.py``.
TUTORIAL = re.compile(r"\d\d_[a-z0-9_]+\.py")
#: Longest a tutorial may take at build time, s (each runs in well under a minute).
TUTORIAL_TIMEOUT_S = 300


def run_tutorials(root: Path) -> list[Path]:
    """Run every tutorial into ``root/tutorials/figures/NN_name/`` (emptied first); the files
    they wrote, ``output.txt`` (what each printed) included."""
    scripts = sorted(
        p for p in (ROOT / "docs" / "tutorials").iterdir() if TUTORIAL.fullmatch(p.name)
    )
    if not scripts:
        raise PluginError("no tutorial found under docs/tutorials/ (NN_name.py)")
    written: list[Path] = []
    for script in scripts:
        out = root / "tutorials" / "figures" / script.stem
        shutil.rmtree(out, ignore_errors=True)
        out.mkdir(parents=True)
        start = time.perf_counter()
        try:
            done = subprocess.run(
                [sys.executable, str(script), str(out)],
                cwd=ROOT,
                capture_output=True,
                text=True,
                timeout=TUTORIAL_TIMEOUT_S,
            )
        except subprocess.TimeoutExpired as exc:
            raise PluginError(f"tutorial {script.name} took more than {exc.timeout} s") from exc
        if done.returncode != 0:
            raise PluginError(
                f"tutorial {script.name} exited with {done.returncode}:\n{done.stderr[-2000:]}"
            )
        (out / "output.txt").write_text(done.stdout)
        log.info("tutorial %s: %.1f s", script.name, time.perf_counter() - start)
        written += [p for p in sorted(out.rglob("*")) if p.is_file()]
    return written


# What the tutorials' pages embed; the rest of what they write (C sources, a sweep's database)
# stays in the build folder.
_SHOWN = {".png", ".svg", ".txt"}


def on_files(files: Files, config: Any) -> Files:
    files.append(File.generated(config, "cli.md", content=cli_markdown()))
    vendor = vendor_dir()
    katex = vendor / "assets" / "katex" / "katex.min.js"
    if not katex.is_file():
        raise PluginError(
            f"KaTeX not found at {katex}: build the site with docs/build.sh, which fetches the "
            "pinned KaTeX with npm (or set TETHERBAR_DOCS_VENDOR to a directory holding "
            "assets/katex/)"
        )
    for path in sorted((vendor / "assets").rglob("*")):
        if path.is_file():
            files.append(
                File(
                    path.relative_to(vendor).as_posix(),
                    src_dir=str(vendor),
                    dest_dir=config["site_dir"],
                    use_directory_urls=config["use_directory_urls"],
                )
            )
    # last: the KaTeX check above fails fast, before the tutorials run
    root = TUTORIALS_BUILD
    for path in run_tutorials(root):
        if path.suffix in _SHOWN and path.parent.name != "c":
            files.append(
                File(
                    path.relative_to(root).as_posix(),
                    src_dir=str(root),
                    dest_dir=config["site_dir"],
                    use_directory_urls=config["use_directory_urls"],
                )
            )
    return files
