"""Many runs: suites, campaigns and tuning (Dask), the readings study, Table 3."""
