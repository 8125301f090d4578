"""GPOcc++ on the surround rig of ``GPOcc/Drive-v0`` (the paper's outdoor, nuScenes-style setting).

The indoor model, losses and checkpoint format, configured for the outdoor classes, the ego grid and
the six synchronised views of a step: :mod:`perception.drive.config` (the model and training
settings), :mod:`perception.drive.dataset` (clips of the drive data set of
:mod:`perception.data.drive`), :mod:`perception.drive.surround` (one surround step through the model
and its splat on the ego grid), :mod:`perception.drive.train` (the training run),
:mod:`perception.drive.mapper` (the mapper ``Drive-v0`` loads for ``mapper="gpocc"``) and
:mod:`perception.drive.evaluate` (the nuScenes-layout table on held-out streets).
"""
