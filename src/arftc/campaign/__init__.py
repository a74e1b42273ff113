"""Monte Carlo campaigns: many drawn variations of a scenario, compared across controllers.

One concept per module:

* :mod:`~arftc.campaign.spec` -- the resolved campaign file (validated by :mod:`arftc.config.campaign`);
* :mod:`~arftc.campaign.draws` -- distributions and the seeded draws of each run;
* :mod:`~arftc.campaign.store` -- the SQLite store of finished runs (and trajectories);
* :mod:`~arftc.campaign.runner` -- running one run, and many on a process pool or Dask;
* :mod:`~arftc.campaign.summary` -- success rates, quantiles, worst runs, plots, summary.md.

See ``docs/campaigns.md``.
"""

__all__ = ["CampaignError", "CampaignSpec", "load_spec"]


def __getattr__(name: str):  # type: ignore[no-untyped-def]
    # lazily: arftc.config.campaign imports .draws, and .spec imports arftc.config.campaign
    if name in __all__:
        from . import spec

        return getattr(spec, name)
    raise AttributeError(name)
