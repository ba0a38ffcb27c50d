"""The team: the cooperative coupling of the agents' DMPs (``cooperation``), its integration
(``rollout``, the compiled loop in ``rollout_kernel``), the team model record (``model``), a
replay and its metrics (``replay``, ``team_metrics``). The top of the core: imports
``core.dmp`` and ``core.gp``; nothing in the core imports it."""
