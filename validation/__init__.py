"""Validation runs: the paper's studies through the service, reported beside the paper's claims."""
