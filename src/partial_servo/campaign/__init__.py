"""Monte Carlo campaigns over scenario distributions, run on Dask distributed (local by default,
a cluster by address), resumable: :mod:`partial_servo.campaign.spec` (the files and their
draws), :mod:`partial_servo.campaign.runner` (the engine and the results table),
:mod:`partial_servo.campaign.trial` (one run and its row). The report is
:mod:`partial_servo.report.campaign_report`."""

from partial_servo.campaign.spec import Campaign, Distribution, load_campaign

__all__ = ["Campaign", "Distribution", "load_campaign"]
