"""The dashboard: pages served by the API app, reading the same REST API."""
