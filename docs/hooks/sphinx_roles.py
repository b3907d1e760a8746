"""Griffe extension: Sphinx roles in the docstrings shown as code in the API reference.

The docstrings name other objects the Sphinx way (``:func:`tocopt.solver.steps.newton.x```,
``:class:`~tocopt.Robot```), which mkdocstrings would print literally. Here each becomes
inline code of the name it points to (the last component where Sphinx's ``~`` asks for
it); the docstrings themselves are left as they are.
"""

from __future__ import annotations

import re

from griffe import Extension

_ROLE = re.compile(r":(?:py:)?(?:meth|func|class|mod|data|attr|exc|obj):`(~?)([^`]+)`")


def _plain(match: re.Match) -> str:
    target = match[2]
    return f"`{target.rsplit('.', 1)[-1] if match[1] else target}`"


class SphinxRoles(Extension):
    def on_instance(self, *, obj, **kwargs) -> None:
        if obj.docstring is not None:
            obj.docstring.value = _ROLE.sub(_plain, obj.docstring.value)
