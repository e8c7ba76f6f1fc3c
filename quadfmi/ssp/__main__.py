"""``python -m quadfmi.ssp``: rewrite the committed sources ``ssp/<formation>/``."""

from quadfmi.ssp.writer import write_committed_sources

write_committed_sources()
