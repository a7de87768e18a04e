"""The compiled inner loops (numba), one module per concern, as scikit-learn splits
its k-means kernels:

- ``_common``: the caching ``njit``, the block size, the query-row readers, the
  BMU's tie rule (eq. 3), and the robot keys' rounding, narrowing and last keys
  with their tie-breaks (shared by ``keys`` and ``cues``);
- ``training``: the paper's online rule (eqs. 3-9) and its quantization error (eq. 10);
- ``nearest``: every nearest-unit and nearest-row question (eq. 3, section II.D);
- ``batch``: the batch map's per-unit sums and the mean distance to given BMUs (eq. 10);
- ``keys``: the associative method's robot keys and first robots (section III, extended);
- ``cues``: cue posteriors, and the cue keys and first robots (``socm.core.cue``).

Callers import from the concern module (``from socm.core._kernels.nearest import
nearest_units``, or lazily through ``socm.core._lazy``); this package itself
imports nothing, so it costs nothing until a kernel is used. socm 0.1's
``socm._kernels`` (``socm._moved``) is this package; its functions had other
signatures, so no names are forwarded here.
"""
