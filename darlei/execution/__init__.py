"""The machinery that runs trainings: executors (local worker processes, Ray), the worker that
trains one job, and batches of jobs. It knows nothing of selection (docs/architecture.md)."""
