"""Text from users, files and the network, made inert before it reaches the page.

viser renders markdown with raw HTML allowed, so a keep-out volume named
``<iframe srcdoc="<script>...">`` would run script in every tab. ``md`` turns any text
into markdown that displays exactly that text: HTML's specials become entities, markdown's
punctuation is backslash-escaped (so ``*``, ``|`` or ``[x](javascript:...)`` cannot
format, break a table or make a link) and line breaks become spaces (a name cannot start
a new block). Every piece of text the console did not write itself goes through it.
"""

from __future__ import annotations

import re

_HTML = {"&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;", "'": "&#39;"}
_MARKDOWN = re.compile(r"([\\`*_{}\[\]()#+\-.!|~=:^$])")
_LINE_BREAKS = re.compile(r"[\r\n\u2028\u2029\x0b\x0c]+")
_CONTROL = re.compile(r"[\x00-\x08\x0e-\x1f\x7f]")


def md(text: object, max_chars: int = 500) -> str:
    """``text`` as inert markdown, at most ``max_chars`` characters of it (then "…")."""
    s = str(text)
    if len(s) > max_chars:
        s = s[:max_chars] + "…"
    s = _CONTROL.sub("", _LINE_BREAKS.sub(" ", s))
    s = _MARKDOWN.sub(r"\\\1", s)
    return "".join(_HTML.get(c, c) for c in s)
