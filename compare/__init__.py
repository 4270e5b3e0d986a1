"""The comparison harness: detector registry, metrics, evaluation, reports and the CLI."""
