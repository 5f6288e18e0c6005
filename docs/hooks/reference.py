"""MkDocs hook: the references generated from the code, so they cannot drift from it.

* ``<!-- teleadapt-cli -->`` (docs/reference/cli.md): every command's ``--help``, from teleadapt's own
  argparse parsers;
* ``<!-- teleadapt-readme -->`` (docs/index.md): the README, its links made relative to docs/, so the
  home page is the README and never a copy of it;
* ``<!-- teleadapt-api -->`` (docs/reference/python.md): one mkdocstrings entry per public name of
  ``import teleadapt as ta``, from the table ``teleadapt._API`` that loads them.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

CLI_MARK = "<!-- teleadapt-cli -->"
API_MARK = "<!-- teleadapt-api -->"
README_MARK = "<!-- teleadapt-readme -->"
ROOT = Path(__file__).resolve().parents[2]


def cli_reference() -> str:
    """Markdown: the top-level usage, then every subcommand's ``--help`` under its own heading."""
    os.environ["COLUMNS"] = "100"  # argparse wraps at the terminal's width: fix it for a stable page
    from teleadapt.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    parts = ["```text", parser.format_help().rstrip(), "```"]
    for name, command in sub.choices.items():
        parts += ["", f"## `teleadapt {name}`", "", "```text", command.format_help().rstrip(), "```"]
    return "\n".join(parts)


def api_reference() -> str:
    """Markdown: ``::: module.attribute`` under a heading per public name, in the order of ``__all__``."""
    import teleadapt

    parts = []
    for name in teleadapt.__all__:
        if name in teleadapt._API:
            module, attr = teleadapt._API[name]
            parts += [f"## `ta.{name}`", "", f"::: {module}.{attr}", "    options:"]
            parts += ["      show_root_heading: false", ""]
    return "\n".join(parts)


def on_page_markdown(markdown: str, page, config, files) -> str:
    if README_MARK in markdown:
        readme = (ROOT / "README.md").read_text(encoding="utf-8")
        markdown = markdown.replace(README_MARK, readme.replace("](docs/", "]("))
    if CLI_MARK in markdown:
        markdown = markdown.replace(CLI_MARK, cli_reference())
    if API_MARK in markdown:
        markdown = markdown.replace(API_MARK, api_reference())
    return markdown
