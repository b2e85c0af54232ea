"""Benchmarks behind ``gear-twin bench``: each module measures one thing and returns table rows."""
