"""Every figure frontier4d draws (matplotlib, Agg backend). The core modules never import this."""
