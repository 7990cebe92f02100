"""The book's code blocks: tokens drawn like plain text lose their span and nothing else changes."""

from __future__ import annotations

import html
import importlib.util
import pathlib
import re

import pytest
from pygments import highlight
from pygments.formatters import HtmlFormatter
from pygments.lexers import get_lexer_by_name
from pygments.style import Style
from pygments.styles import get_style_by_name
from pygments.token import Keyword, Name, Operator, Punctuation, Text

ROOT = pathlib.Path(__file__).resolve().parent.parent
THEME = ("a11y-high-contrast-light", "a11y-high-contrast-dark")
SOURCE = "from magcal_lite import ekf\n\nkf = ekf.thesis_filter(params, n_trials=4)  # comment\nx = kf.x[:, 0] ** 2\n"


@pytest.fixture(scope="module")
def plain_tokens():
    spec = importlib.util.spec_from_file_location("plain_tokens", ROOT / "_ext" / "plain_tokens.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _text(markup: str) -> str:
    return html.unescape(re.sub(r"<[^>]+>", "", markup))


def _classes(markup: str) -> set[str]:
    return set(re.findall(r'<span class="([^"]*)">', markup))


def test_names_and_punctuation_of_the_theme_lose_their_spans_and_the_text_stays(plain_tokens) -> None:
    styles = [get_style_by_name(name) for name in THEME]
    plain = plain_tokens.drawn_as_text(styles)
    assert {Name, Punctuation} <= plain
    assert not {Keyword, Operator, Name.Builtin, Text} & plain
    lexer = get_lexer_by_name("ipython3")
    before = highlight(SOURCE, lexer, HtmlFormatter())
    after = highlight(SOURCE, lexer, plain_tokens.formatter_for(styles)())
    assert _text(after) == _text(before) and _text(after).strip() == SOURCE.strip()
    assert {"n", "p"} <= _classes(before)
    assert not {"n", "p", "nn"} & _classes(after)
    assert {"kn", "o", "c1", "mi"} <= _classes(after)
    assert after.count("<span") < before.count("<span") / 2
    assert after.startswith('<div class="highlight plain-tokens">') and before.startswith('<div class="highlight">')
    text_only = highlight("just words\n", get_lexer_by_name("text"), plain_tokens.formatter_for(styles)())
    assert text_only.startswith('<div class="highlight">')  # nothing written as plain text: no class


def test_the_stylesheet_gives_plain_text_the_colour_the_spans_had_in_each_scheme(plain_tokens) -> None:
    """The theme draws plain text in a <pre> in its own colour: the block's rule restores the style's."""
    styles = dict(zip(("light", "dark"), (get_style_by_name(name) for name in THEME), strict=True))
    rules = plain_tokens.stylesheet(styles).splitlines()
    assert len(rules) == 2
    for rule, (scheme, style) in zip(rules, styles.items(), strict=True):
        name_colour = style.style_for_token(Name)["color"]
        assert rule == f'html[data-theme="{scheme}"] div.highlight.plain-tokens > pre {{ color: #{name_colour}; }}'


class _ColouredNames(Style):
    styles = {Text: "#000000", Name: "#aa0000", Punctuation: "#000000"}


def test_a_style_that_colours_names_keeps_their_spans(plain_tokens) -> None:
    plain = plain_tokens.drawn_as_text([get_style_by_name(THEME[0]), _ColouredNames])
    assert Name not in plain and Punctuation in plain
    after = highlight(SOURCE, get_lexer_by_name("python"), plain_tokens.formatter_for([_ColouredNames])())
    assert "n" in _classes(after) and "p" not in _classes(after)


def test_bad_styles_are_refused(plain_tokens) -> None:
    with pytest.raises(ValueError, match="at least one"):
        plain_tokens.drawn_as_text([])
    with pytest.raises(TypeError, match="Pygments style classes; got str"):
        plain_tokens.drawn_as_text(["a11y-high-contrast-light"])


def test_the_book_s_theme_uses_the_styles_checked_here() -> None:
    """The pydata theme's defaults are the two styles above, and the book does not change them."""
    import pydata_sphinx_theme

    conf = pathlib.Path(pydata_sphinx_theme.__file__).parent / "theme" / "pydata_sphinx_theme" / "theme.conf"
    text = conf.read_text(encoding="utf-8")
    assert f"pygments_light_style = {THEME[0]}" in text and f"pygments_dark_style = {THEME[1]}" in text
    assert "pygments_" not in (ROOT / "_config.yml").read_text(encoding="utf-8")
