"""An mhmr plugin: the EWMA trust model and the trusted_nearest allocation policy."""
