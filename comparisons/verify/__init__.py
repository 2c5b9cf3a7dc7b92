"""Verification: run a model on the engines (runs), compare each run's metrics with the
reference's under derived tolerances (compare, tolerances), rate their histories
(ratings), and the typed results that hold it all (results)."""
