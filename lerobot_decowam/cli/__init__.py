"""Console scripts of the DECOWAM package."""
