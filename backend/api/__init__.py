"""Thin routes: parse the request, call backend.store / backend.jobs, return schemas."""
