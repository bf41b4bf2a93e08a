"""service: the millcal command line, REST API and workers."""
