"""Project-level checks: generated notebooks in sync, pins in step, the built book self-contained."""

from __future__ import annotations

import pathlib
import re
import subprocess
import sys

import pytest

from magcal_lite import environment

ROOT = pathlib.Path(__file__).resolve().parent.parent
HTML = ROOT / "_build" / "html"


def test_notebooks_match_their_myst_sources():
    result = subprocess.run([sys.executable, str(ROOT / "tools" / "notebooks.py"), "check"],
                            capture_output=True, text=True)
    assert result.returncode == 0, result.stderr


def test_tested_versions_are_the_locked_pins():
    lock = dict(re.findall(r"^([A-Za-z0-9_.-]+)==(\S+)", (ROOT / "requirements.lock").read_text(), re.M))
    lock = {name.lower().replace("_", "-"): version for name, version in lock.items()}
    for name, version in environment.TESTED_VERSIONS.items():
        assert lock.get(name) == version, f"{name}: environment says {version}, lock says {lock.get(name)}"


def test_environment_check_passes_here_and_explains_a_mismatch(monkeypatch):
    assert environment.check_environment(strict=True).ok
    monkeypatch.setitem(environment.TESTED_VERSIONS, "numpy", "0.0.1")
    report = environment.check_environment()
    assert not report.ok and report.differing == ["numpy"]
    assert "requirements.lock" in str(report)
    with pytest.raises(RuntimeError, match="numpy"):
        environment.check_environment(strict=True)


def test_environment_check_stops_on_a_missing_required_package(monkeypatch):
    monkeypatch.setattr(environment, "_installed", lambda name: None if name == "scipy" else "1")
    with pytest.raises(RuntimeError, match="scipy"):
        environment.check_environment()


def _built_pages() -> list[pathlib.Path]:
    if not HTML.is_dir():
        pytest.fail(f"no built book at {HTML}: run `make book` first (`make test` does)")
    return sorted(HTML.glob("book/*.html"))


def test_every_toc_page_is_built():
    toc = re.findall(r"(?:file|root):\s*(\S+)", (ROOT / "_toc.yml").read_text())
    built = {p.relative_to(HTML).with_suffix("").as_posix() for p in _built_pages()}
    assert set(toc) <= built


def test_built_code_writes_names_and_punctuation_as_plain_text():
    """_ext/plain_tokens.py is in the build: its code blocks have no span for a name or a ``(``."""
    texts = {page.name: page.read_text(encoding="utf-8") for page in _built_pages()}
    blocks = {name: re.findall(r'<div class="highlight(?: plain-tokens)?"><pre>(.*?)</pre>', text, re.S)
              for name, text in texts.items()}
    assert sum(map(len, blocks.values())) > 100
    spans = {name: sum(len(re.findall(r'<span class="(?:n|nn|nx|p|pm)">', b)) for b in code)
             for name, code in blocks.items()}
    assert not any(spans.values()), {name: n for name, n in spans.items() if n}
    css = (HTML / "_static" / "plain_tokens.css").read_text(encoding="utf-8")
    assert 'data-theme="light"' in css and 'data-theme="dark"' in css
    assert all("plain_tokens.css" in text for text in texts.values())


def test_built_pages_load_nothing_from_outside():
    """Math is typeset by the bundled MathJax: no script, style or image comes from a CDN."""
    for page in _built_pages():
        html = page.read_text(encoding="utf-8")
        remote = re.findall(r'<(?:script|link|img)[^>]+(?:src|href)="(https?://[^"]+)"', html)
        assert not remote, f"{page.name} loads {remote}"
        if 'class="math' in html:
            local = re.findall(r'<script[^>]+src="([^"]*mathjax[^"]*)"', html, re.I)
            assert local and not any(src.startswith(("http:", "https:", "//")) for src in local), (
                f"{page.name} has math but no bundled MathJax script: {local}")


def test_every_public_module_is_in_the_api_reference():
    import pkgutil

    import magcal_lite

    api = (ROOT / "book" / "api.md").read_text(encoding="utf-8")
    public = [m.name for m in pkgutil.walk_packages(magcal_lite.__path__, "magcal_lite.")
              if not any(part.startswith("_") for part in m.name.split("."))]
    missing = [name for name in public if f".. automodule:: {name}\n" not in api]
    assert not missing, f"book/api.md lacks {missing}"


def test_every_module_the_package_imports_is_declared():
    """`pip install .[all]` must give every module of the package what it imports."""
    import ast
    import tomllib

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    extras = project["optional-dependencies"]
    name = lambda req: re.match(r"[A-Za-z0-9_.-]+", req).group(0).lower()
    declared = {name(r) for r in project["dependencies"]}
    declared |= {name(r) for reqs in extras.values() for r in reqs if not r.startswith("magcal_lite")}
    assert set(extras["all"][0].split("[")[1].rstrip("]").split(",")) == set(extras) - {"all"}, \
        "the extra 'all' must name every other extra"
    provided_by = {"llvmlite": "numba"}               # numba's own dependency, imported by its kernels
    imported = set()
    for path in (ROOT / "magcal_lite").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                imported |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                imported.add(node.module.split(".")[0])
    third_party = imported - set(sys.stdlib_module_names) - {"magcal_lite"}
    missing = {m for m in third_party if provided_by.get(m, m) not in declared}
    assert not missing, f"imported by magcal_lite but not declared in pyproject.toml: {sorted(missing)}"


def test_the_build_read_every_page_from_the_parallel_execution():
    """tools/execute_pages.py runs the pages before the build; the build must find each of them in
    the cache by its code's hash. A page the build had to run again would leave a second record."""
    cache_dir = ROOT / "_build" / ".jupyter_cache"
    if not HTML.exists() or not cache_dir.exists():
        pytest.skip("needs the built book (make book)")
    from jupyter_cache import get_cache

    sys.path.insert(0, str(ROOT / "tools"))
    try:
        import execute_pages
    finally:
        sys.path.remove(str(ROOT / "tools"))
    cache = get_cache(str(cache_dir))
    records = cache.list_cache_records()
    pages = execute_pages.toc_pages()
    assert len(pages) >= 10, pages
    assert len(records) == len(pages), (
        f"{len(records)} executed notebooks in the cache for {len(pages)} pages: the build executed"
        " some pages again (their hash differs from tools/execute_pages.py's reading)")
    hashes = {r.hashkey for r in records}
    for page in pages:
        _, key = cache.create_hashed_notebook(execute_pages.read_page(page))
        assert key in hashes, f"{page.name} was not found in the cache by its hash"
