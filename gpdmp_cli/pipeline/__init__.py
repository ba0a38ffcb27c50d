"""The workflows of gpdmp without typer: what each command does, callable from scripts/tests.

=============  ==================================================================================
module         workflow
=============  ==================================================================================
record         config + raw recordings -> demos.h5 (``gpdmp record``)
train          demos.h5 + config -> model.h5 (``gpdmp train``); ``train_team`` config -> TeamModel
replay         model.h5 -> replay.h5, metrics, joint CSVs, Rerun (``gpdmp replay``); ReplayOptions
plots          the plumbing of ``gpdmp plot``: replay files, demonstrations, units, figure files
report         record + train + replays + every figure in one PDF/HTML (``gpdmp plot report``)
bundled        the bundled scenarios and the cache of ``gpdmp replay`` without a model
=============  ==================================================================================

Imports flow one way: cli -> pipeline -> {io, viz} -> robot -> core (docs/architecture.md).
"""
