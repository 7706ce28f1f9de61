"""The math of learning from choices: choice models, the belief and its sampler,
acquisitions, the query search, costs and stopping, and measures."""
