"""The seed's experiment and its extensions, with simulated users: protocol, study, drift, figures."""
