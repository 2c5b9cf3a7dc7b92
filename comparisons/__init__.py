"""Runs, engine-vs-reference comparisons with derived tolerances, summaries and the CLI."""
