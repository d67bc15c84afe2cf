"""Test-session configuration.

Hypothesis draws new examples on every local run.  CI sets ``HYPOTHESIS_PROFILE=ci``:
the same examples every run (``derandomize``), so a landing is never decided by a lucky
or unlucky draw; a failure found locally is saved in ``.hypothesis/`` and replayed.
"""

from __future__ import annotations

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True, print_blob=True)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))
