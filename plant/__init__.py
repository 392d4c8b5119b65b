"""Plant models: parameters, mode shapes, PZT laws, the coupled ROM and the Exudyn truth plant."""
