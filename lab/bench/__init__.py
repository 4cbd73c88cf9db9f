"""Benchmarks behind ``swarm-gcs bench``: each module prints a table with its peers side by side."""
