"""The `etruck` command line: one module per verb, the parser and error contract in `main`."""
from .main import build_parser, main

__all__ = ["build_parser", "main"]
