"""Controller comparison: complexity measured from the one formulation, runs, tables and figures (issue 6)."""
