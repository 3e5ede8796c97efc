"""What the book needs and users do not: figures, the results files of the chapters, the
scorecard against the thesis, and the offline book assets.

Modules: :mod:`gaitlib.book.plotting` (one module per chapter), :mod:`~gaitlib.book.results`
(``results/<chapter>.json`` and captioned tables), :mod:`~gaitlib.book.scorecard`,
:mod:`~gaitlib.book.assets` (bundled MathJax, offline checks, notebook refresh).

May import: every other layer.
Must not import: nothing is above it; no other layer imports it.
"""
