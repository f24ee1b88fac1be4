"""A run's record on disk: atomic files, and reading a finished run back."""
