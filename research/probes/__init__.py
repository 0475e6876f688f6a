"""Probes: one-off measurements behind the research notes (`python -m research.probes.<name>`)."""
