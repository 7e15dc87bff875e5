"""Data files of the pipeline (the action-kind table)."""
