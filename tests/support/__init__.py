"""Helpers shared across the test folders and bench/: free loopback ports and zenoh endpoints
(`net`), the README's example problem (`problems`), fresh PostgreSQL databases (`pg`).

`tests/conftest.py` puts `tests/` on sys.path, so a test or a folder's `*_support.py` imports
`from support.net import free_port`; a module that bench/ imports too puts it there itself.
"""
