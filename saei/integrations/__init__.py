"""Optional integrations with third-party learners (``saei.integrations.sb3``).

Nothing here is imported by ``import saei``; each submodule imports its
framework itself and needs the matching extra (``pip install saei[sb3]``).
"""
