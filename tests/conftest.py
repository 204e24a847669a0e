import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

from hypothesis import settings  # noqa: E402

# Property tests draw the same examples on every run and machine (no random seed, no example
# database): a CI run and a fresh checkout see the same suite. A clean clone once failed where
# CI had passed, on an example only one of them drew.
settings.register_profile("deterministic", derandomize=True, database=None)
settings.load_profile("deterministic")
