//! Per-point Parquet results: schema, atomic writes, reading and reconciliation.
