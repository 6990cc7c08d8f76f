"""Campaigns: the analysis of every log of a field dataset on Dask (`campaign`)."""

from trackan.batch.campaign import BatchResult, run_batch

__all__ = ["BatchResult", "run_batch"]
