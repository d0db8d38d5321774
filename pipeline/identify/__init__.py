"""Identification: module parameters fitted to a campaign's run-matched simulations.

- :mod:`~pipeline.identify.settings`: the split of the runs into training and validation (the
  ``[identify]`` table is parsed with the manifest: :mod:`pipeline.core.settings_identify`);
- :mod:`~pipeline.identify.free`: the free parameters resolved against the campaign's models
  (start values, bounds, priors, units, the runs each one moves);
- :mod:`~pipeline.identify.problem`: one run's weighted residual for given parameter values;
- :mod:`~pipeline.identify.pool`: the runs' simulations on the pipeline's engine (forked
  processes or a Dask cluster);
- :mod:`~pipeline.identify.fit`: the bounded least squares with the identifiability check;
- :mod:`~pipeline.identify.covariance`: the autocorrelation-corrected covariance;
- :mod:`~pipeline.identify.campaign`: a campaign's problems from its processed outputs, the
  fit, and every run simulated and compared again with the identified parameters;
- :mod:`~pipeline.identify.vehicles`: identified vehicle files;
- :mod:`~pipeline.identify.document`: the identification JSON.

The method is described in docs/identify.md.
"""
