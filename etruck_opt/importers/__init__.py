"""Importers that turn published benchmark files into etruck-opt instances (see docs/instance-format.md)."""
