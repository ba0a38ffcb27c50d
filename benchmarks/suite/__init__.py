"""The benchmark suite behind ``benchmarks/bench_suite.py`` (its docstring says how the
timings are taken and what each section measures).

Modules, imports flowing one way (``run -> {sections, targets} -> workers -> data, measure``):

============================  ================================================================
``run``                       the sizes of a full and a --quick run, ``main``: sections in order,
                              the targets, the JSON file
``sections/<name>``           one module a section: it measures (in workers or in process),
                              prints its table and returns its part of the JSON
``targets``                   the "targets" block, computed from the sections' results
``workers``                   the subprocess protocol (``run_worker``, ``serve``) and the
                              measurements that run in a worker (fits, scikit-learn, memory)
``fit_record``                what a worker reads from a trained model's fit record
``tables``                    reading and formatting the rows the workers return
``replay_setup``              the predictor tables and ring cooperations a replay runs with
``measure``                   timing, peak memory, exact LML, code version, train defaults
``data``                      the synthetic demonstrations and the 2-D curve
============================  ================================================================

gpdmp_cli, scikit-learn and movement_primitives are imported inside the functions that use
them, so that a worker imports only what its measurement needs.
"""
