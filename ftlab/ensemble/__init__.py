"""Ensembles: η(n) and η∞ as statistics over independent realisations.

Data flow: scenes -> `folder` (plan, seeds, one run folder per realisation)
-> `run` (the sweep machinery: local workers or dask.distributed) ->
`tables` (realisations.csv, ensemble.csv, summary.json, from `stats`) ->
`figures`. ``ftlab ensemble SCENE ... --realisations N --out DIR``;
``docs/ensembles.md``.
"""
from ftlab.ensemble.folder import SEED_RULE, realisation_seed
from ftlab.ensemble.run import run_ensemble
from ftlab.ensemble.tables import is_ensemble_folder

__all__ = ["SEED_RULE", "realisation_seed", "run_ensemble", "is_ensemble_folder"]
