"""An mkdocs hook: the pages' TeX becomes MathML as the site is built (latex2mathml, in the docs
extra), so the math shows without a script or a network; browsers draw MathML themselves."""

from __future__ import annotations

import html
import re

from latex2mathml.converter import convert

# pymdownx.arithmatex (generic mode) wraps inline math as \( \) in a span, displayed math as \[ \] in a div
MATH = re.compile(r'<(span|div) class="arithmatex">\s*\\[(\[](.*?)\\[)\]]\s*</\1>', re.DOTALL)


def to_mathml(match: re.Match) -> str:
    display = "block" if match.group(1) == "div" else "inline"
    return convert(html.unescape(match.group(2)).strip(), display=display)


def on_page_content(content: str, **kwargs) -> str:
    return MATH.sub(to_mathml, content)
