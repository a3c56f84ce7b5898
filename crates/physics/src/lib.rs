//! Coated-grain friction law, mu(I) closures and the mean-field models (pure library).
