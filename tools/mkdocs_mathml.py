"""MkDocs hook: the math that pymdownx.arithmatex marks (``$...$``, ``$$...$$``) becomes MathML.

Rendered at build time by latex2mathml, so the pages need no JavaScript and no CDN, at build
or at view time: every current browser draws MathML itself. A formula latex2mathml cannot
convert fails the build, naming the page and the formula, and so does a ``$$`` left in the text
(a display formula Markdown did not see as a block, e.g. indented wrongly in a list).
"""

from __future__ import annotations

import html
import re

from latex2mathml.converter import convert

# arithmatex's generic output: \( ... \) in a span, \[ ... \] in a div
_INLINE = re.compile(r'<span class="arithmatex">\\\((.*?)\\\)</span>', re.S)
_BLOCK = re.compile(r'<div class="arithmatex">\\\[(.*?)\\\]</div>', re.S)


# environments latex2mathml lays out as a table only under their starred display names
_ENVIRONMENTS = {"aligned": "align*", "gathered": "gather*"}


def _mathml(tex: str, display: str, where: str) -> str:
    tex = html.unescape(tex).strip()
    for name, known in _ENVIRONMENTS.items():
        tex = tex.replace(f"\\begin{{{name}}}", f"\\begin{{{known}}}")
        tex = tex.replace(f"\\end{{{name}}}", f"\\end{{{known}}}")
    try:
        out = convert(tex, display=display)
    except Exception as error:  # latex2mathml raises several kinds
        raise ValueError(f"{where}: cannot render the formula {tex!r}: {error}") from error
    if "<mi>&</mi>" in out:  # an alignment mark outside a table: printed, not aligned
        raise ValueError(f"{where}: '&' outside an alignment environment in {tex!r}")
    return out


_CODE = re.compile(r"<pre\b.*?</pre>|<code\b.*?</code>", re.S)


def render(text: str, where: str = "page") -> str:
    """Replace arithmatex's marked formulas in HTML ``text`` by MathML."""
    text = _BLOCK.sub(lambda m: _mathml(m.group(1), "block", where), text)
    text = _INLINE.sub(lambda m: _mathml(m.group(1), "inline", where), text)
    prose = _CODE.sub("", text)
    if "$$" in prose:
        i = prose.index("$$")
        raise ValueError(f"{where}: a display formula was not rendered: {prose[i : i + 80]!r}")
    return text


def on_page_content(html_text, page, config, files):
    return render(html_text, page.file.src_path)
