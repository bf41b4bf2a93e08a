"""Shared pytest configuration: a deterministic Hypothesis profile."""

from hypothesis import HealthCheck, settings

# Derandomised, database-free and deadline-free: every run draws the same
# examples, so a failure is reproducible and the suite time is predictable
# (the first example of a test may include Numba compilation).
settings.register_profile(
    "dem",
    derandomize=True,
    database=None,
    deadline=None,
    print_blob=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.load_profile("dem")
