"""Subcommands of the ``ahv-analysis`` command line (see ``ahv_analysis.cli``)."""
