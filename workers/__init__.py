"""Execution: the Celery app, its tasks, the YADE child, the beacon and the sweeper (README.md)."""
