"""Independent reference solutions the compiler is checked against (offline only)."""
