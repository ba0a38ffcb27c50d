"""Sizes and tolerances of the GP machinery that settings and notes name, apart from the
machinery itself so that reading a config or a model imports neither it nor scipy."""

#: Default of ``[gp] max_basis``: the most basis functions of one reduced-rank approximation
#: (``core.gp.hilbert``).
MAX_BASIS = 1_024
#: The largest bound on the normal equations' rounding error of a posterior's predictive std
#: [signal_std] that ``core.gp.hilbert.solve.solve_posterior`` accepts; above it, the streamed
#: QR. The predictor table's tolerance (``core.dmp.fit_notes.TABLE_TOL``); the bound is 11-18x
#: the measured error.
NORMAL_EQUATIONS_TOL = 1e-7
