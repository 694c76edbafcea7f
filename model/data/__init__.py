"""Furnace files shipped with the model."""
