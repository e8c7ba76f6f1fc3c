"""The views of a run's results folder, above the formation's metrics (:mod:`quadfmi.formation`).

:mod:`~quadfmi.views.flight` reads a results folder for drawing (the rows sampled, the quads, their
colours, supervision); :mod:`~quadfmi.views.plots` draws the paper's figures,
:mod:`~quadfmi.views.report` writes ``report.html`` and :mod:`~quadfmi.views.animate` the moving
picture. The commands over them (``quadfmi run``, ``animate``, ``compare``, ``sweep``) sit in
the package root and its ``sweep/``.
"""
