"""Monte Carlo campaigns: many drawn variations of a scenario, compared across controllers.

One concept per module:

* :mod:`~arftc.campaign.file` -- the campaign file's models (validation, JSON Schema);
* :mod:`~arftc.campaign.spec` -- the resolved campaign: each run's scenario;
* :mod:`~arftc.campaign.draws` -- distributions and the seeded draws of each run;
* :mod:`~arftc.campaign.store` -- the SQLite store of finished runs (and trajectories);
* :mod:`~arftc.campaign.runner` -- running one run, and many on a process pool or Dask;
* :mod:`~arftc.campaign.summary` -- success rates, quantiles, worst runs, plots, summary.md;
* :mod:`~arftc.campaign.binned` -- success against each drawn parameter (binned, Wilson).

See ``docs/campaigns.md``.
"""

from .spec import CampaignError, CampaignSpec, load_spec

__all__ = ["CampaignError", "CampaignSpec", "load_spec"]
