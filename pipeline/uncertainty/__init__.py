"""Uncertainty and sensitivity: a campaign's parameter sweep, its bands and its indices.

In flow order:

- the manifest's ``[uncertainty]`` table, parsed when the manifest is loaded
  (:mod:`pipeline.core.settings_uncertainty`; ``campaign.uncertainty``);
- :mod:`~pipeline.uncertainty.distributions`: the distributions as unit factors;
- :mod:`~pipeline.uncertainty.sampling`: the seeded Sobol' (Saltelli) and Morris designs;
- :mod:`~pipeline.uncertainty.setup`: each swept run set up once from the processed outputs;
- :mod:`~pipeline.uncertainty.kernel`: many simulations of one scenario in a compiled loop;
- :mod:`~pipeline.uncertainty.batch`: one run's sweep over a chunk of parameter sets;
- :mod:`~pipeline.uncertainty.chunks`: the tasks (chunks of simulations) and their store;
- :mod:`~pipeline.uncertainty.engine`: where the chunks run (local pool or Dask cluster);
- :mod:`~pipeline.uncertainty.sweep`: the campaign's sweep over every swept run;
- :mod:`~pipeline.uncertainty.outputs`: what each simulation yields;
- :mod:`~pipeline.uncertainty.analysis`: bands, MSE distributions, Sobol' and Morris indices;
- :mod:`~pipeline.uncertainty.layout`: where the stage writes below processed/.

The sweep and its outputs are described in docs/formats.md, "Uncertainty".
"""
