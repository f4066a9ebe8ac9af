"""Suite-wide settings.

Hypothesis is imported here, before any test starts a thread: CPython 3.11.7 can fail
``ast.parse`` with "AST constructor recursion depth mismatch" when a module is first compiled
while other threads run, and hypothesis is otherwise imported lazily mid-run.
Hypothesis runs derandomized, so every run draws the same examples (seeded, like every
other random generator in the suite).
"""

import hypothesis

hypothesis.settings.register_profile("wamctl", derandomize=True, deadline=None, print_blob=True)
hypothesis.settings.load_profile("wamctl")
