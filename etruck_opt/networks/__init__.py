"""Transportation networks: the synthetic generator and the California reader."""
