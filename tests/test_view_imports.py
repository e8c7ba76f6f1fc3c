"""`quadfmi run` imports the views' modules beside the step loop (``quadfmi.run._ViewImports``):
only once the steps have begun, Python's switch interval short meanwhile and as it was after."""

from __future__ import annotations

import sys

import numpy as np

from quadfmi.run import IMPORT_SWITCH_INTERVAL, _ViewImports


def rows(*times):
    return np.array([(t,) for t in times], dtype=[("time", float)])


def test_the_imports_start_with_the_first_rows_after_the_start_and_are_waited_for(monkeypatch):
    monkeypatch.setattr(sys, "getswitchinterval", lambda: 0.005)
    intervals = []
    monkeypatch.setattr(sys, "setswitchinterval", intervals.append)
    imports = _ViewImports(figures=True, report=True, start=1.0)
    assert "quadfmi.views.plots" in imports.names and "quadfmi.views.report" in imports.names
    imports.record(rows(1.0))                      # the start's row: the set-up is still going on
    assert imports._thread is None and intervals == []
    imports.record(rows(1.01, 1.02))
    thread = imports._thread
    assert thread is not None and intervals == [IMPORT_SWITCH_INTERVAL]
    imports.record(rows(1.03))
    assert imports._thread is thread               # one thread, started once
    imports.wait()
    assert not thread.is_alive() and intervals == [IMPORT_SWITCH_INTERVAL, 0.005]
    assert "quadfmi.views.plots" in sys.modules and "quadfmi.views.report" in sys.modules


def test_after_a_failure_the_interval_is_put_back_without_waiting(monkeypatch):
    intervals = []
    monkeypatch.setattr(sys, "setswitchinterval", intervals.append)
    imports = _ViewImports(figures=True, report=False, start=0.0)
    imports.names = ["no_such_module_of_quadfmi", "quadfmi.views.plots"]   # a failing import stops the thread
    imports.record(rows(0.5))
    imports.wait(done=False)
    assert intervals[-1] == sys.getswitchinterval() and imports._thread is None


def test_nothing_is_imported_without_figures_or_report(monkeypatch):
    intervals = []
    monkeypatch.setattr(sys, "setswitchinterval", intervals.append)
    imports = _ViewImports(figures=False, report=False, start=0.0)
    imports.record(rows(0.5))
    imports.wait()
    assert imports.names == [] and intervals == []
