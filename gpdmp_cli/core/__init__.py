r"""Pure numerics, arranged by what they model; imports flow one way (``tests/test_layering.py``):

    team -> dmp -> gp         team: cooperation, rollout, replay, metrics
                 \-> demos    dmp: one agent's DMP, its training and fit record
                              gp: the GP regression (exact, reduced-rank), predictor, LWR
                              demos: demonstrations and their preprocessing

``choices`` (a validator) is shared by all of them.
"""
