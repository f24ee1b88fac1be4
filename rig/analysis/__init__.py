"""After a run: figures, comparison and export. Reads records only; never runs anything."""
