"""Run-simulation stage: each motion run's scenario started from the measured state.

:mod:`~pipeline.runsim.events` finds sim t = 0 (release or thrust onset),
:mod:`~pipeline.runsim.tilt` the tilt of the tracking frame, and
:mod:`~pipeline.runsim.simulate` builds the initial state and inputs and simulates.
"""
