"""Test-wide settings: generated datasets go to a throw-away directory unless one is given."""

import os
import tempfile

os.environ.setdefault("ACTIVERL_DATA_DIR", tempfile.mkdtemp(prefix="activerl-test-data-"))
# Tiny per-step matmuls are many times slower with threaded BLAS.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
