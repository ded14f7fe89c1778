"""MkDocs hooks for the tetherbar site (listed under ``hooks:`` in ``mkdocs.yml``).

- ``cli.md`` is generated at build time from ``tetherbar --help`` and ``tetherbar COMMAND
  --help`` (in-process, through :func:`tetherbar.cli.main`), so the page cannot go stale and
  nothing generated is committed.
- The KaTeX files (fetched at a pinned version by ``docs/build.sh`` into
  ``build/docs-vendor/``, or ``$TETHERBAR_DOCS_VENDOR``) are added to the site under
  ``assets/katex/``, so the maths renders offline, from the site itself.
- The tutorials (``docs/tutorials/NN_name.py``) are run at build time, each into
  ``tutorials/figures/NN_name/`` of a folder of this build only (under ``build/``, removed at
  the end, so that two builds at once do not share it); their figures are added to the site,
  where the tutorial pages embed them, and a line ``<!-- output of NN_name.py -->`` of a page
  becomes what that script printed. A tutorial that fails fails the build.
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
import tempfile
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


#: What each tutorial printed in this build, by script name; and the folder it wrote to.
_OUTPUTS: dict[str, str] = {}
_RUNS: list[Path] = []
_OUTPUT_LINE = re.compile(r"^<!-- output of (\S+) -->$", re.MULTILINE)


#: The tutorial scripts, in their order: ``docs/tutorials/NN_name.py``.
TUTORIAL = re.compile(r"\d\d_[a-z0-9_]+\.py")
#: Longest a tutorial may take at build time, s (each runs in well under a minute).
TUTORIAL_TIMEOUT_S = 300


def run_tutorials(root: Path) -> tuple[list[Path], dict[str, str]]:
    """Run every tutorial into ``root/tutorials/figures/NN_name/``; the files they wrote and
    what each printed, by script name."""
    scripts = sorted(
        p for p in (ROOT / "docs" / "tutorials").iterdir() if TUTORIAL.fullmatch(p.name)
    )
    if not scripts:
        raise PluginError("no tutorial found under docs/tutorials/ (NN_name.py)")
    written: list[Path] = []
    printed: dict[str, str] = {}
    for script in scripts:
        # run from root with a relative folder: what the script prints names no temporary path
        relative = Path("tutorials", "figures", script.stem)
        out = root / relative
        out.mkdir(parents=True)
        start = time.perf_counter()
        try:
            done = subprocess.run(
                [sys.executable, str(script), str(relative)],
                cwd=root,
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
        printed[script.name] = done.stdout
        log.info("tutorial %s: %.1f s", script.name, time.perf_counter() - start)
        written += [p for p in sorted(out.rglob("*")) if p.is_file()]
    return written, printed


# What the tutorials' pages embed; the rest of what they write (C sources, a sweep's database)
# is not part of the site.
_SHOWN = {".png", ".svg"}


def on_page_markdown(markdown: str, page: Any, **kwargs: Any) -> str:
    """``<!-- output of NN_name.py -->`` on a line: what that tutorial printed, as text."""

    def output(match: re.Match[str]) -> str:
        name = match.group(1)
        if name not in _OUTPUTS:
            raise PluginError(
                f"{page.file.src_uri}: no tutorial {name!r} ran (known: {sorted(_OUTPUTS)})"
            )
        return f"```text\n{_OUTPUTS[name].rstrip()}\n```"

    return _OUTPUT_LINE.sub(output, markdown)


def _remove_runs() -> None:
    while _RUNS:
        shutil.rmtree(_RUNS.pop(), ignore_errors=True)


def on_post_build(config: Any) -> None:
    _remove_runs()


def on_build_error(error: Exception) -> None:
    _remove_runs()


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
    (ROOT / "build").mkdir(exist_ok=True)
    root = Path(tempfile.mkdtemp(prefix="docs-tutorials-", dir=ROOT / "build"))
    _RUNS.append(root)
    written, printed = run_tutorials(root)
    _OUTPUTS.clear()
    _OUTPUTS.update(printed)
    for path in written:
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
