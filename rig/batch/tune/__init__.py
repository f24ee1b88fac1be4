"""Gain tuning with Optuna: trials evaluated on the campaign's Dask cluster in parallel, the study in SQLite."""
