# Jupyter Book v1 configuration (jupyter-book==1.0.4.post1).
title: "Magnetometer calibration for small satellites"
author: "The magcal_lite authors"
copyright: "2026"
logo: ""
only_build_toc_files: true

exclude_patterns:
  - .venv
  - .venv/**
  - .axe
  - .axe/**
  - _build
  - notebooks
  - exercises
  - tests
  - benchmarks
  - tools
  - _ext
  - magcal_lite
  - README.md
  - "**/.ipynb_checkpoints"

execute:
  # `make book` runs the pages in parallel (tools/execute_pages.py) into the build's jupyter-cache,
  # beside the build, which reads each page's outputs from there once it is stored
  # (_ext/await_pages.py; it runs any page it does not find).
  execute_notebooks: cache
  timeout: 300
  stderr_output: warn
  raise_on_error: true
  allow_errors: false

parse:
  myst_enable_extensions:
    - amsmath
    - dollarmath
    - colon_fence
    - deflist
    - substitution

bibtex_bibfiles:
  - references.bib

html:
  use_repository_button: false
  use_issues_button: false
  use_edit_page_button: false

latex:
  latex_documents:
    targetname: magcal.tex

sphinx:
  local_extensions:
    page_assets: _ext/
    single_page: _ext/
    accessibility: _ext/
    search_tweaks: _ext/
    figure_links: _ext/
    break_identifiers: _ext/
    plain_tokens: _ext/
    await_pages: _ext/
  extra_extensions:
    - sphinx_exercise
    - sphinx_proof
    - sphinx_togglebutton
    - sphinx_design
    - sphinx-mathjax-offline
    - sphinx.ext.autodoc
    - sphinx.ext.napoleon
    - magcal_lite.equations
  config:
    exercise_style: solution_follow_exercise
    bibtex_reference_style: author_year
    nb_execution_show_tb: true
    nb_merge_streams: true
    nb_render_markdown_format: myst
    numfig: true
    math_numfig: true
    math_eqref_format: "({number})"
    autodoc_typehints: none
    autodoc_member_order: bysource
    napoleon_numpy_docstring: true
    napoleon_google_docstring: false
    # Types in numpydoc docstrings ("array_like, shape (..., 3)") are prose, not cross-references.
    nitpick_ignore_regex:
      - [py:class, ".*"]
    suppress_warnings: []
    html_show_copyright: true
    # Formulas are not keyboard stops (MathJax's menu puts each into the tab order by default;
    # it still opens on a right click). Its assistive MathML stays on for screen readers.
    mathjax3_config:
      options:
        menuOptions:
          settings:
            inTabOrder: false
