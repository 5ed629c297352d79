"""MCAP recording and reading, decoding analyses, figures and the report."""
