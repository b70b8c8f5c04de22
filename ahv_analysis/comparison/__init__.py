"""Controller comparison: complexity from the one formulation, runs, tables, figures."""
