"""ahv_analysis subpackage."""
