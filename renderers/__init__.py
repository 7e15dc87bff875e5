"""renderers: see docs/architecture.md."""
