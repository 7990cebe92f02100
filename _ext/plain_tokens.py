"""Code that the highlighting draws like plain text is written as plain text, without a span.

Pygments wraps every token of a code block in a ``<span>`` of its type's class, also the tokens
that the book's two colour schemes draw exactly like the block's plain text: in the theme's
styles (``a11y-high-contrast-light`` and ``-dark``) names and punctuation (``n``, ``nn``, ``nx``,
``p``, ``pm``) have the plain text's colour and no weight or slant of their own. Those spans are
about half of all the spans of the book's pages (31 000 of 66 000). This extension's formatter
writes such tokens as plain text: the page looks the same, in both schemes, with fewer elements
for the browser, for a screen reader and for the accessibility check to walk. Which types are
plain is computed from the theme's two styles when the builder starts, so a style that colours
names keeps their spans.

Plain text in a ``<pre>`` takes the theme's text colour (``--pst-color-text-base``, #222832 in
light mode), not the style's (#080808), so a block whose tokens were written as plain text gets
the class ``plain-tokens``, and ``plain_tokens.css`` (written into the build's ``_static/``)
gives that block's ``<pre>`` the style's text colour in each scheme: what the spans drew.
"""

from __future__ import annotations

import pathlib
from collections.abc import Iterable, Iterator
from typing import Any

from pygments.formatters import HtmlFormatter
from pygments.style import StyleMeta
from pygments.styles import get_style_by_name
from pygments.token import STANDARD_TYPES, Text, _TokenType
from pygments.util import ClassNotFound

#: pydata-sphinx-theme's options naming the styles of its light and dark schemes, and the value
#: of ``data-theme`` on the page's root that selects each.
STYLE_OPTIONS = {"light": "pygments_light_style", "dark": "pygments_dark_style"}
#: The class of a code block with tokens written as plain text, and its stylesheet.
BLOCK_CLASS = "plain-tokens"
CSS_FILE = "plain_tokens.css"


def drawn_as_text(styles: Iterable[StyleMeta]) -> frozenset[_TokenType]:
    """The standard token types that every one of ``styles`` draws exactly as plain text.

    A type qualifies when its style (colour, background, weight, slant, underline, border, font)
    equals that of ``Text`` in every style. Plain text itself is left out: it has no span.
    """
    styles = list(styles)
    if not styles:
        raise ValueError("styles must name at least one Pygments style")
    for style in styles:
        if not isinstance(style, StyleMeta):
            raise TypeError(f"styles must hold Pygments style classes; got {type(style).__name__}")
    return frozenset(
        ttype for ttype in STANDARD_TYPES
        if STANDARD_TYPES[ttype]
        and all(style.style_for_token(ttype) == style.style_for_token(Text) for style in styles)
    )


class PlainTokensFormatter(HtmlFormatter):
    """Pygments' HTML formatter that writes the token types of :attr:`plain` as plain text."""

    plain: frozenset[_TokenType] = frozenset()

    def format_unencoded(self, tokensource: Iterable[tuple[_TokenType, str]], outfile: Any) -> None:
        tokens = list(tokensource)
        cssclass = self.cssclass
        if any(ttype in self.plain for ttype, _ in tokens):
            self.cssclass = f"{cssclass} {BLOCK_CLASS}".strip()
        try:
            super().format_unencoded(self._as_text(tokens), outfile)
        finally:
            self.cssclass = cssclass

    def _as_text(self, tokens: Iterable[tuple[_TokenType, str]]) -> Iterator[tuple[_TokenType, str]]:
        plain = self.plain
        for ttype, value in tokens:
            yield (Text if ttype in plain else ttype), value


def formatter_for(styles: Iterable[StyleMeta]) -> type[PlainTokensFormatter]:
    """A :class:`PlainTokensFormatter` whose plain types are those ``styles`` draw as text."""
    plain = drawn_as_text(styles)
    return type("PlainTokensFormatter", (PlainTokensFormatter,), {"plain": plain})


def theme_styles(app: Any) -> dict[str, StyleMeta] | None:
    """The theme's Pygments style of each scheme ("light", "dark"), or None when one of them
    cannot be loaded."""
    from pydata_sphinx_theme.utils import get_theme_options_dict

    options = get_theme_options_dict(app)
    defaults = app.builder.theme.get_options() if getattr(app.builder, "theme", None) else {}
    styles = {}
    for scheme, key in STYLE_OPTIONS.items():
        name = options.get(key) or defaults.get(key)
        try:
            styles[scheme] = get_style_by_name(name)
        except (ClassNotFound, TypeError):
            return None  # the theme falls back to other styles: keep every span
    return styles


def stylesheet(styles: dict[str, StyleMeta]) -> str:
    """The rules that give a ``plain-tokens`` block's text its style's plain-text colour, per scheme."""
    rules = []
    for scheme, style in styles.items():
        colour = style.style_for_token(Text)["color"]
        if colour:
            rules.append(f'html[data-theme="{scheme}"] div.highlight.{BLOCK_CLASS} > pre {{ color: #{colour}; }}')
    return "\n".join(rules) + "\n"


def use_formatter(app: Any) -> None:
    highlighter = getattr(app.builder, "highlighter", None)
    if app.builder.format != "html" or highlighter is None:
        return
    styles = theme_styles(app)
    if styles is not None:
        highlighter.formatter = formatter_for(styles.values())
    # Every page links the stylesheet: without the styles it is empty, as no block has the class.
    app.builder.plain_tokens_css = stylesheet(styles) if styles is not None else ""


def write_stylesheet(app: Any, exception: Exception | None) -> None:
    css = getattr(app.builder, "plain_tokens_css", None)
    if exception is None and css is not None:
        static = pathlib.Path(app.outdir) / "_static"
        static.mkdir(parents=True, exist_ok=True)
        (static / CSS_FILE).write_text(css, encoding="utf-8")


def setup(app: Any) -> dict[str, bool]:
    app.connect("builder-inited", use_formatter)
    app.connect("build-finished", write_stylesheet)
    app.add_css_file(CSS_FILE)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
