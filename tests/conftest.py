"""Shared pytest configuration: hypothesis profiles, one inductor cache per CPU capability,
Python's Ctrl-C handler.

``ci`` (the default) keeps property tests fast; ``thorough`` runs many more
examples: ``SAEI_HYPOTHESIS_PROFILE=thorough python -m pytest``.
"""

import getpass
import os
import signal
import tempfile

from hypothesis import HealthCheck, settings

settings.register_profile(
    "ci", max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.register_profile("thorough", max_examples=2000, deadline=None)
settings.load_profile(os.environ.get("SAEI_HYPOTHESIS_PROFILE", "ci"))

# PyTorch's inductor cache is not keyed on ATEN_CPU_CAPABILITY: kernels compiled for
# AVX2 by an earlier run are reused, and fail to build, under ATEN_CPU_CAPABILITY=default.
if capability := os.environ.get("ATEN_CPU_CAPABILITY"):
    os.environ.setdefault(
        "TORCHINDUCTOR_CACHE_DIR",
        os.path.join(tempfile.gettempdir(), f"torchinductor_{getpass.getuser()}_{capability}"),
    )

# A shell that starts the tests in the background without job control (``pytest &`` in a
# script) makes them ignore SIGINT, and Python then keeps it ignored; the tests of Ctrl-C
# handling send themselves one and need Python's own handler.
if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)
