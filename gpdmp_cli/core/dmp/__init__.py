"""The DMP of one agent: the canonical system and forcing targets (``dmp``), the trained
forcing term as a fit record (``forcing``), its training (``train``), diagnoses
(``diagnostics``) and notes (``fit_notes``), and the agent's model record (``model``). Imports
``core.gp`` (the regression) and ``core.demos`` (the demonstrations), never ``core.team``."""
