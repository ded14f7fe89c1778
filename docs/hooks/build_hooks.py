"""MkDocs hooks for the tetherbar site (listed under ``hooks:`` in ``mkdocs.yml``).

- ``cli.md`` is generated at build time from ``tetherbar --help`` and ``tetherbar COMMAND
  --help`` (in-process, through :func:`tetherbar.cli.main`), so the page cannot go stale and
  nothing generated is committed.
- The KaTeX files (fetched at a pinned version by ``docs/build.sh`` into
  ``build/docs-vendor/``, or ``$TETHERBAR_DOCS_VENDOR``) are added to the site under
  ``assets/katex/``, so the maths renders offline, from the site itself.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
from pathlib import Path
from typing import Any

from mkdocs.exceptions import PluginError
from mkdocs.structure.files import File, Files

ROOT = Path(__file__).resolve().parents[2]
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
    return files
