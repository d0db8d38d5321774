"""Compare stage: simulation against measurement, and the campaign summary.

:mod:`~pipeline.compare.compare` aligns time and frame and computes the metrics of one run,
:mod:`~pipeline.compare.joints` checks that the joint held, and
:mod:`~pipeline.compare.summary` gathers the campaign's table (the paper's Table II).
"""
