"""Demonstrations and their processing: the ``Demonstration`` record (``demo``), preprocessing
(``preprocess``: smoothing, filters, segments, the derivative route), data-quality warnings
(``quality``) and the rules of the recorded streams (``streams``). Imports no other part of
the core."""
