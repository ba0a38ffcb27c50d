"""gpdmp's HDF5 helpers: checked opening and content digests (``files``), the guard against
files that point outside themselves (``guard``), field checks (``fields``) and compressed time
series deflated in threads (``deflated``)."""
