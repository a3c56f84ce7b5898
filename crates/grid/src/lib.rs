//! grid.yaml parsing, lazy expansion and content-addressed point ids.
