"""pytest set-up shared by every test; the verification problems live in ``dgseg.problems``.

Hypothesis runs with a fixed profile: ``derandomize`` makes every run draw the same examples (a
CI failure can be reproduced, and a pass does not depend on luck), and no deadline, since an
example's time depends on the machine's load, not on the code.
"""

from __future__ import annotations

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True, deadline=None, max_examples=100)
settings.register_profile("explore", deadline=None, max_examples=2000)
settings.load_profile(os.environ.get("DGSEG_HYPOTHESIS_PROFILE", "ci"))
