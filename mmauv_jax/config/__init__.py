"""Configuration: the parameter schema, parameter pytrees and options, TOML loading and validation."""
