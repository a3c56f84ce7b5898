//! Summariser: atlas dataset with derived flow-curve columns, and figures.
