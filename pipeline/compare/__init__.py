"""Compare stage: simulation against measurement, and the campaign summary.

:mod:`~pipeline.compare.compare` aligns time and frame and computes the metrics of one run
into a :class:`~pipeline.compare.result.Comparison` (its JSON document is written and read in
:mod:`~pipeline.compare.result`), :mod:`~pipeline.compare.decay` the free-decay metrics,
:mod:`~pipeline.compare.joints` checks that the joint held,
:mod:`~pipeline.compare.summary` gathers the campaign's table (the paper's Table II) and
:mod:`~pipeline.compare.paper` holds the paper's reference numbers.
"""
