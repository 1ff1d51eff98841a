"""Human-facing output: PNG plots and text tables of missions and artifacts."""
