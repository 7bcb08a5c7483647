"""Jinja2 templates of the report pages (``templates/*.html.j2``, shipped as package data).

Autoescaping is on for every template and an undefined variable is an error: values
reach the pages as plain text and numbers, escaped where they are written; a value
that is HTML already would have to be passed as :class:`markupsafe.Markup`.
"""

from __future__ import annotations

import contextlib
import functools
import os
from pathlib import Path
from typing import Any

from jinja2 import BaseLoader, Environment, PackageLoader, StrictUndefined, select_autoescape

from snakeshape.errors import SnakeshapeError

#: Where the templates are, inside the ``snakeshape.report`` package.
TEMPLATE_DIR = "templates"


def make_environment(loader: BaseLoader | None = None) -> Environment:
    """An environment for the report templates (``loader``: default, the package's)."""
    return Environment(
        loader=loader or PackageLoader("snakeshape.report", TEMPLATE_DIR),
        autoescape=select_autoescape(
            enabled_extensions=("html", "html.j2"), default_for_string=True, default=True
        ),
        undefined=StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
        keep_trailing_newline=True,
    )


@functools.cache
def environment() -> Environment:
    """The shared environment (templates are compiled once per process)."""
    return make_environment()


def render(name: str, **context: Any) -> str:
    """The template ``name`` rendered with ``context``."""
    return environment().get_template(name).render(**context)


def write_text_atomic(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and :func:`os.replace`."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, path)
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise SnakeshapeError(f"{path}: cannot write ({exc.strerror or exc})") from None
