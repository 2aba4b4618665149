"""Parameter sweeps: plans from the [sweep] table, chunked and sharded execution with resume, figures."""
