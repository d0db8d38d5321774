"""The make-rule generator: per-run rules from the campaign manifests
(:mod:`~pipeline.rules.makerules`, run by ``reconflab rules``)."""
