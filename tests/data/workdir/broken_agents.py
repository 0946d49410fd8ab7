"""A module that fails on import (for the bad-input corpus)."""

raise RuntimeError("broken at import")
