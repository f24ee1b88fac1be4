"""A run's record on disk: atomic files, the record as a typed model with its outcomes and exit statuses (schema),
and reading a finished run back."""
