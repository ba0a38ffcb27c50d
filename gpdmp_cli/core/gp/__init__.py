"""The regression of a forcing term over the phase: the exact GP (``gp``, with its data,
hyperparameters, kernel, likelihood and optimiser), the reduced-rank GP for long recordings
(``hilbert``), the noise of several demonstrations (``noise``), the real-time predictor table
(``predictor``) and the LWR baseline (``lwr``). Imports no other part of the core."""
