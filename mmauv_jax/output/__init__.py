"""Writing results: parquet, JSON and TOML files, generic figure kinds."""
