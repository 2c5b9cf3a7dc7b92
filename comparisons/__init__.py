"""Everything after the engines: runs and their comparison with the reference (verify),
the studies (convergence, stability, calibration), sweeps, regression checks, rendering,
the seed's material as an extension, and the API over them all (api)."""
