"""A diagnosis' report.md as HTML: CommonMark with tables, raw HTML off, relative links to the stored files.

The report quotes the upload (test ids, file names), so raw HTML in it is shown as text,
never passed through; markdown-it also refuses ``javascript:`` and similar link targets.
"""

from __future__ import annotations

import html
from collections.abc import Callable
from urllib.parse import unquote, urlsplit


def _relative(target: str) -> str | None:
    """The file name a relative link points at (``./fit.png`` → ``fit.png``), or None for other links."""
    parts = urlsplit(target)
    if parts.scheme or parts.netloc or target.startswith(("/", "#")):
        return None
    path = unquote(parts.path)
    while path.startswith("./"):
        path = path[2:]
    return path or None


def render_markdown(text: str, url_of: Callable[[str], str | None]) -> str:
    """HTML of ``text``; ``url_of(name)`` gives the URL of a stored file (None: leave the link as written)."""
    try:
        from markdown_it import MarkdownIt
    except ImportError:  # the dependency is declared; this keeps a broken install readable
        return f"<pre>{html.escape(text)}</pre>"

    md = MarkdownIt("commonmark", {"html": False}).enable("table")
    tokens = md.parse(text)

    def fix(token, attr):
        target = token.attrGet(attr)
        name = _relative(str(target)) if target else None
        url = url_of(name) if name else None
        if url:
            token.attrSet(attr, url)

    stack = list(tokens)
    while stack:
        t = stack.pop()
        if t.type == "image":
            fix(t, "src")
        elif t.type == "link_open":
            fix(t, "href")
        stack.extend(t.children or [])
    return md.renderer.render(tokens, md.options, {})
