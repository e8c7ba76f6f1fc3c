"""SSP systems: the formations (:mod:`~quadfmi.ssp.formations`), the SSD/SSV writer and archive
packing (:mod:`~quadfmi.ssp.writer`), and the reader of an archive (:mod:`~quadfmi.ssp.reader`).

``python -m quadfmi.ssp`` rewrites the committed sources ``ssp/<formation>/`` from the formations.
"""
