"""Fault campaigns: thousands of offline runs with statistics, on dask.distributed (docs/campaign.md).

spec     the validated campaign spec, its design (axis values per run) and each run's scenario
run      one run -> one table row (metrics only), cached setups per worker process
store    the results directory: Parquet parts, runs.parquet, atomic writes, resume
execute  the Dask side: LocalCluster or --scheduler, batching, progress
report   statistics, figures, the worst runs with reproducing scenarios
"""
from .spec import CampaignSpec, run_seed  # noqa: F401
