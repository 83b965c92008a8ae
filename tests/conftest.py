import os
import sys
from pathlib import Path

from hypothesis import HealthCheck, settings

# JIT compilation makes first calls slow; deadlines would measure the compiler, not the code.
settings.register_profile(
    "default",
    deadline=None,
    max_examples=60,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile("thorough", deadline=None, max_examples=500)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "default"))

# the reference implementations in tests/_references are imported as `_references.*`
sys.path.insert(0, str(Path(__file__).parent))
