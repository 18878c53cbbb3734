"""Queries live here, not in routes. Rows are turned into schemas before they leave."""
