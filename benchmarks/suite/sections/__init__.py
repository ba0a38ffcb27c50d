"""The eight sections of the suite, one module each, in the order ``suite.run`` runs them:
``fit_vs_m`` [1], ``headline`` [2], ``growth`` [3], ``exact_size`` [4], ``replay_cost`` [5],
``peer`` [6], ``memory`` [7], ``team`` [8]. Each ``bench_*`` measures, prints its table and
returns the dict stored under its key of the JSON."""
