"""Offline jobs: feature reports, training, model selection and evaluation (``python -m app.training …``)."""
