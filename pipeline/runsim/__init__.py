"""Run-simulation stage: each motion run's scenario started from the measured state.

:mod:`~pipeline.runsim.events` finds sim t = 0 (release or thrust onset),
:mod:`~pipeline.runsim.tilt` the tilt of the tracking frame, :mod:`~pipeline.runsim.state`
the initial state, :mod:`~pipeline.runsim.inputs` the thruster inputs,
:mod:`~pipeline.runsim.refine` the least-squares refinements (start time, joint tilt), and
:mod:`~pipeline.runsim.simulate` runs the steps. :mod:`~pipeline.runsim.record` is the typed
record of how a simulation was set up (sim.parquet's ``run_simulation``).
"""
