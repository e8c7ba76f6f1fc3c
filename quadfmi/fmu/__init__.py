"""The FMUs: the plant (:mod:`~quadfmi.fmu.plant`), the controllers generated from the laws
(:mod:`~quadfmi.fmu.codegen`, :mod:`~quadfmi.fmu.controllers`, the pythonfmu variant in
:mod:`quadfmi.fmu.pythonfmu`), their native build and the build of everything
(:mod:`~quadfmi.fmu.build`).
"""
