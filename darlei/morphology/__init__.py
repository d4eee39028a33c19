"""UNIMAL morphologies: genomes as plain data, growth, mutation, validation and MJCF output."""
