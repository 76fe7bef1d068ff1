"""Thin HTTP adapter over ``app.core``: routes, schemas, dependencies and the error mapping."""
