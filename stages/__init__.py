"""One module per stage, each with `run(ctx)`: read inputs, call domain code, write outputs."""
