"""The base every wing stands on: paths and file writing, provenance, the machine (precision, allocator), the
paper's numbers and the one registry (games, regimes, training cells, pages)."""
