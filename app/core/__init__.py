"""Pure domain code: geometry, frames, features, search, learning. Never imports FastAPI."""
