"""Shared pytest configuration: hypothesis profiles.

``ci`` (the default) keeps property tests fast; ``thorough`` runs many more
examples: ``SAEI_HYPOTHESIS_PROFILE=thorough python -m pytest``.
"""

import os

from hypothesis import HealthCheck, settings

settings.register_profile(
    "ci", max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)
settings.register_profile("thorough", max_examples=2000, deadline=None)
settings.load_profile(os.environ.get("SAEI_HYPOTHESIS_PROFILE", "ci"))
