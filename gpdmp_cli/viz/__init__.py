"""Visualisation: the only rerun (and matplotlib) code of gpdmp.

``viz.rerun`` streams a replay (arms, paths, demonstrations, the held object and the
cooperation signals) to a Rerun viewer or an ``.rrd`` file. Nothing is imported here, so that
importing one viz module does not pull in the libraries of the others.
"""
