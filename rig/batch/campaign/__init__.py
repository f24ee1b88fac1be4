"""Campaigns: every point of a sweep × controller × seed, run on Dask, collected as one table (campaign.parquet)."""
