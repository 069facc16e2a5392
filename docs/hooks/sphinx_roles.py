"""MkDocs hook: show the docstrings' reST cross-reference roles as plain code.

The docstrings use Sphinx roles (``:class:`Stack```, ``:meth:`~wbc.Scheduler.step```), which
Markdown renders as the role name followed by code. This hook drops the role prefix, shortens a
``~``-qualified name to its last part, as Sphinx does, and turns a trailing reST literal marker
(``::``) into a colon.
"""

from __future__ import annotations

import re

_ROLE = re.compile(r":(?:class|meth|func|attr|data|mod|exc|obj|const|py:\w+):(?=<code>)")
_TILDE = re.compile(r"<code>~(?:[\w]+\.)*([\w]+(?:\(\))?)</code>")
_LITERAL = re.compile(r"\s?::(</p>)")


def on_page_content(html: str, **kwargs) -> str:
    """Rewrite the rendered HTML of a page (API pages are the ones with roles)."""
    html = _ROLE.sub("", html)
    html = _TILDE.sub(r"<code>\1</code>", html)
    return _LITERAL.sub(r":\1", html)
