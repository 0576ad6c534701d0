"""A mkdocs hook: Sphinx cross-reference roles in the numpydoc docstrings, shown as code.

The docstrings write ``:class:`~asami_prob.Log``` (numpydoc's habit), which mkdocstrings renders
as the text ``:class:`` before the code ``~asami_prob.Log``. This drops the role, and with a
leading ``~`` every part of the dotted name but the last, as Sphinx would show it.
"""

import re

_ROLE = re.compile(r":(?:py:)?(?:class|func|meth|mod|data|attr|exc|obj|const|ref|term):<code>(~?)([^<]+)</code>")


def _shown(match: re.Match) -> str:
    tilde, name = match.groups()
    return f"<code>{name.rsplit('.', 1)[-1] if tilde else name}</code>"


def on_page_content(html: str, **kwargs) -> str:
    return _ROLE.sub(_shown, html)
