"""Support code that knows nothing of preference learning: argument checks, seeds,
registries, files and archives, parallel jobs, media."""
