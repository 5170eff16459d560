"""PDF and HTML error reports built from one report model."""
