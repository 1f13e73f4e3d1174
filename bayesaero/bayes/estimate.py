"""One posterior of a campaign by a named method: the step shared by the sweep variants
(:func:`.sweep.variant_task`) and the leave-one-trial-out folds (:func:`.loo.fold_task`)."""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

import xarray as xr

from .model import CampaignModel

if TYPE_CHECKING:
    from ..campaign import Campaign

#: Methods of :func:`estimate_posterior`.
METHODS = ("laplace", "nuts")


def estimate_posterior(campaign: Campaign, method: str, *, init: Mapping[str, Any] | None,
                       options: Mapping[str, Any] | None = None, draws: int, tune: int = 1000, chains: int = 2,
                       seed: int = 0, cores: int | None = None, out_dir: str | None = None,
                       provenance: Mapping[str, Any] | None = None,
                       prior_draws: int | None = None) -> tuple[CampaignModel, xr.DataTree, dict[str, Any]]:
    """The posterior of ``campaign`` by ``method``, its model and its ``estimates.json`` document.

    Parameters
    ----------
    method : {"laplace", "nuts"}
        Laplace: the Gaussian at the mode (``draws`` draws). NUTS: :func:`.sample.sample`
        (``draws`` and ``tune`` per chain, ``chains``), writing into ``out_dir`` when given;
        inside a Dask worker (a daemonic process, which may not fork) its chains are
        sampled one after the other in the worker.
    init : estimates.json document or None
        The start fit (start point and scale).
    options : mapping
        :func:`.model.build_model` keywords.
    prior_draws : int, optional
        NUTS: prior draws stored with the posterior (default :func:`.sample.sample`'s).
    """
    from .model import build_model
    from .summary import estimates

    opts = dict(options or {})
    if method == "nuts":
        from ..parallel import in_worker
        from .sample import sample

        worker = in_worker()
        extra = {} if prior_draws is None else {"prior_draws": prior_draws}
        tree = sample(campaign, out_dir, draws=draws, tune=tune, chains=chains, seed=seed, init=init,
                      cores=1 if worker else cores, chain_processes=False if worker else None,
                      provenance=provenance, **extra, **opts)
        return build_model(campaign, init=init, **opts), tree, json.loads(tree.attrs["_estimates"])
    if method != "laplace":
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    from .laplace import laplace

    campaign_model = build_model(campaign, init=init, **opts)
    tree = laplace(campaign_model, draws=draws, seed=seed)
    est = estimates(campaign_model, tree) | {"method": "laplace", "map_logp": tree.attrs["map_logp"],
                                             "optimizer": tree.attrs["optimizer"],
                                             "provenance": dict(provenance or {})}
    return campaign_model, tree, est


__all__ = ["METHODS", "estimate_posterior"]
