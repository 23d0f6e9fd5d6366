"""Hardware links: where joint commands go and measured joint states come from."""
