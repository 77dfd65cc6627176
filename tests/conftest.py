"""Shared pytest configuration: hypothesis profiles, one inductor cache per CPU capability.

``ci`` (the default) keeps property tests fast; ``thorough`` runs many more
examples: ``SAEI_HYPOTHESIS_PROFILE=thorough python -m pytest``.
"""

import getpass
import os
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
