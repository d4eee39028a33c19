"""Asynchronous tournament evolution over an aging window."""
