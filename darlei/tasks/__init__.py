"""Batched tasks: the flat-terrain locomotion task and its arena."""
